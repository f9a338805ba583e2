# TripoSR's chair with its photo, at the project defaults (profile paper, 5 cm, the material
# rule over [5e4, 5e5], task both): the acceptance figure of issue 21 (its colours in the image
# loss against the photo, and the appearance floor).  `physcomp run bench/chair_manifest.yaml -o OUT`
defaults:
  material: {E: [5.0e+4, 5.0e+5], nu: 0.45, rho: 1000}   # the material rule (SPEC 2)
entries:
  - {id: chair_triposr, method: TripoSR, path: ../../shared/data/meshes/triposr_chair_mesh.obj,
     image: ../../shared/data/meshes/triposr_chair_input.png}
