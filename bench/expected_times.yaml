# The README's timed figures in one place: what `python bench/run_all.py --check` reruns and
# compares (README.md "Measured figures" cites this file).  Each figure carries the machine
# factor of the machine that measured it (bench/calibrate.py; 1.0 = the reference machine), so
# that a check on another machine expects readme_s * (its factor / factor).  factor: null
# marks a figure measured before bench/calibrate.py existed: it is compared unscaled until it
# is remeasured (with its factor) on an idle machine.
figures:
  - id: e547_simulate_solve
    what: "e547 forward solve, the solve inside `physcomp simulate` (its printed time; since
      issue 23 with the problem's set-up and the kernels' first load, before it the Newton
      iterations alone)"
    readme_s: 0.67          # README: 0.65-0.69 s in three runs (Newton alone: to remeasure)
    factor: null
    measured: 2026-12-15
  - id: e547_simulate_command
    what: e547 `physcomp simulate` command, start-up and files included
    readme_s: 2.3           # README: 2.2-2.4 s
    factor: null
    measured: 2026-12-15
  - id: e547_optimize_stage
    what: e547 `physcomp optimize --task match`, the stage (summary.json wall_s)
    readme_s: 2.35          # README: 2.3-2.4 s
    factor: null
    measured: 2026-12-15
  - id: e547_optimize_command
    what: e547 `physcomp optimize --task match` command
    readme_s: 3.9           # README: 3.8-4.0 s in three runs
    factor: null
    measured: 2026-12-15
  - id: embedded_run
    what: "`physcomp run data_manifest.yaml` (command 1, five shapes)"
    readme_s: 363           # README: 6 min 3 s, resting scene, load 4-6 (an upper bound)
    factor: null
    measured: 2026-12-20
  - id: shared_run
    what: "`physcomp run bench/shared_manifest.yaml --jobs 2` (13 entries)"
    readme_s: 984           # README: 16 min 24 s, resting scene, load 4-6 (an upper bound)
    factor: null
    measured: 2026-12-20
  - id: tetrahedralize_bunny_paper
    what: stanford-bunny.obj at the paper profile (bench/bench_tetrahedralize.py's wall s)
    readme_s: 14.4          # README / docs/tetrahedralize.md table
    factor: null
    measured: 2026-12-15
  - id: scaling_105k_solve
    what: forward solve of the 105,456-tet box (bench/bench_scaling.py's solve s)
    readme_s: 2.56          # README / docs/tradeoff.md scaling table
    factor: null
    measured: 2026-12-15
