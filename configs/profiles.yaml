# Speed/accuracy profiles of `physcomp run --profile NAME` (pipelines.config.load_settings).
# Each profile overrides fields of the sections of pipelines.config.PipelineSettings; a field
# not named keeps its documented default (the dataclass defaults, which are the paper's
# settings).  `resolution` names a mesh-resolution profile of configs/tetrahedralize.yaml,
# the starting point of the `tetrahedralize` section.  Measured trade: docs/pipeline.md.
profiles:
  fast:        # a first look, the embedded default data, CI: coarse meshes, fewer iterations
    resolution: fast
    optimize:
      max_iter: 40          # Fp iterations (paper: 100)
      max_seconds: 60.0     # wall-time budget of the Fp stage [s] (paper: 600)
      refine_max_iter: 5    # rest-position refinement iterations (paper: 10)
  paper:       # the paper's settings (SPEC defaults)
    resolution: paper
  accurate:    # finer meshes and tighter tolerances, for checking that results converged
    resolution: fine
    solver:
      tol: 1.0e-8
