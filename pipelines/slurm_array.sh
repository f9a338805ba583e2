#!/usr/bin/env bash
# SLURM job-array template for `physcomp run` (copy it, adapt the #SBATCH lines, then submit):
#
#   sbatch --array=0-15 pipelines/slurm_array.sh data_manifest.yaml results
#   # ... when every task has finished:
#   physcomp report results --manifest data_manifest.yaml
#
# Every array task runs one shard of the manifest: physcomp reads SLURM_ARRAY_TASK_ID,
# SLURM_ARRAY_TASK_MIN and SLURM_ARRAY_TASK_COUNT (shard I of N, entries dealt round-robin in
# manifest order) and takes its CPU count from SLURM_CPUS_PER_TASK.  All tasks may share one
# run folder on a shared file system: each entry has its own files, each shard its own log
# (OUT/run-shard-I-of-N.log) and record (OUT/run-shard-I-of-N.json); no two tasks write the
# same file.  Resubmitting the whole array skips the finished stages (those tasks end in
# seconds) and retries only what failed or was interrupted.  To resubmit single tasks, give
# the array's full size, since SLURM_ARRAY_TASK_COUNT is then the number resubmitted:
#
#   sbatch --array=3,7 --export=ALL,SHARDS=16 pipelines/slurm_array.sh data_manifest.yaml results
#
# (Arrays with a step, --array=0-15:2, are not supported: indices must be consecutive.)
#
# Each task holds OUT/run-shard-I-of-N.lock while it runs (released on scancel or the time
# limit: SIGTERM).  A task lost with its node leaves the lock; its resubmission takes it over
# once it is 15 min old (no heartbeat), or at once with --break-lock after OUT.
#
#SBATCH --job-name=physcomp
#SBATCH --cpus-per-task=4
#SBATCH --mem=8G
#SBATCH --time=04:00:00
#SBATCH --output=slurm-%A_%a.out

set -euo pipefail
MANIFEST=${1:?usage: sbatch --array=0-N pipelines/slurm_array.sh MANIFEST OUT [physcomp run options]}
OUT=${2:?usage: sbatch --array=0-N pipelines/slurm_array.sh MANIFEST OUT [physcomp run options]}
shift 2
# The environment with physcomp installed (scripts/setup.sh makes .venv in the repository).
PHYSCOMP=${PHYSCOMP:-physcomp}
if [ -n "${SHARDS:-}" ]; then
  set -- --shard "$SLURM_ARRAY_TASK_ID/$SHARDS" "$@"
fi
# One entry at a time per task, with all the task's CPUs (use --jobs K for K entries at once).
exec "$PHYSCOMP" run "$MANIFEST" -o "$OUT" "$@"
