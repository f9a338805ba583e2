# Speed/accuracy profiles of `physcomp run --profile NAME` (physcomp.profiles.load_settings).
# Each profile overrides fields of the sections of physcomp.profiles.PipelineSettings; a field
# not named keeps its documented default (the dataclass defaults).  The default profile,
# paper, is the dataclass defaults: it overrides nothing (tests/test_defaults.py), so a Python
# caller gets what `physcomp run` uses.  `resolution` names a
# mesh-resolution profile of configs/tetrahedralize.yaml, the starting point of the
# `tetrahedralize` section.  Iteration caps rather than wall-time budgets keep results
# independent of the machine's speed.  Measured trade: docs/tradeoff.md.
#
# Every profile's scene is the default, resting on the floor (physcomp.fem.resting: active-set
# contact, sticking friction, nothing glued).  `contact: true` is for the glued scene
# (`--fixed`, `--fix-below`, `scene: glued`) and for the optimizer's holding model: penalty
# ground contact (physcomp.fem.contact), so that thin parts cannot hang through the floor
# from the attachment.  Contact terms cost nothing where nothing touches.
profiles:
  fast:        # a first look, the embedded default data, CI: coarse meshes, few iterations
    resolution: fast
    solver:
      tol: 1.0e-5
    optimize:
      max_iter: 10          # Fp iterations: only where inverse statics does not converge
                            # (the fallback), or with method fp
      refine_max_iter: 8    # inverse-statics steps over the rest positions (e547: 4 to a
                            # 2e-13 m gap; 2-5 on the shared meshes), then as many
                            # Gauss-Newton steps if it fails
      verify_cold: false    # the evaluate stage simulates the rest shape on its own, from
                            # itself (never from the target), and the standing candidates are
                            # judged by their own resting equilibrium (from the rest shape)
    evaluate:
      image_size: 256
  paper:       # the defaults: the paper's tolerances and image size; L-BFGS, 30 iterations,
    resolution: paper      # instead of 1000 gradient steps (the paper resolution is the
                           # TetrahedralizeSettings defaults)
  accurate:    # finer meshes and tighter tolerances, for checking that results converged
    resolution: fine
    solver:
      tol: 1.0e-8
    optimize:
      max_iter: 100
      refine_max_iter: 15
      refine_rms_tol: 1.0e-10
