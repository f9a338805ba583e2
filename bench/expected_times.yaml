# The README's timed figures in one place: what `python bench/run_all.py --check` reruns and
# compares (README.md "Measured figures" cites this file).  Each figure carries the machine
# factor of the machine that measured it (bench/calibrate.py; 1.0 = the reference machine), so
# that a check on another machine expects readme_s * (its factor / factor).  factor: null
# marks a figure measured before bench/calibrate.py existed: it is compared unscaled until it
# is remeasured (with its factor) on an idle machine.
figures:
  - id: e547_simulate_solve
    what: "e547 forward solve in the default resting scene, the solve inside `physcomp
      simulate` (its printed time: the problems' set-up, the kernels' first load, every
      Newton solve of the active set)"
    readme_s: 4.40        # README: 4.4 s, the default resting scene, the loops compiled ahead of time
    factor: 0.77
    measured: 2026-12-25
  - id: e547_simulate_command
    what: e547 `physcomp simulate` command, start-up and files included
    readme_s: 5.19        # README: 5.2 s, resting, the loops compiled ahead of time
    factor: 0.77
    measured: 2026-12-25
  - id: e547_optimize_stage
    what: e547 `physcomp optimize --task match`, the stage (summary.json wall_s)
    readme_s: 3.84        # README: 3.8 s, the loops compiled ahead of time
    factor: 0.77
    measured: 2026-12-25
  - id: e547_optimize_command
    what: e547 `physcomp optimize --task match` command
    readme_s: 5.60        # README: 5.6 s, the loops compiled ahead of time
    factor: 0.77
    measured: 2026-12-25
  - id: embedded_run
    what: "`physcomp run data_manifest.yaml` (command 1, five shapes)"
    readme_s: 205         # README: 3 min 25 s, resting scene with the carving and the landing step, idle
    factor: 0.79
    measured: 2026-12-25
  - id: shared_run
    what: "`physcomp run bench/shared_manifest.yaml --jobs 2` (13 entries)"
    readme_s: 408         # README: 6 min 48 s, resting scene with the carving and the landing step, idle
    factor: 0.79
    measured: 2026-12-25
  - id: tetrahedralize_bunny_paper
    what: stanford-bunny.obj at the paper profile (bench/bench_tetrahedralize.py's wall s)
    readme_s: 25.5        # README / docs/tetrahedralize.md: 25.5 s, idle
    factor: 0.56
    measured: 2026-12-20
  - id: scaling_105k_solve
    what: forward solve of the 105,456-tet box (bench/bench_scaling.py's solve s)
    readme_s: 3.50        # README / docs/tradeoff.md: 3.50 s, idle
    factor: 0.56
    measured: 2026-12-20
