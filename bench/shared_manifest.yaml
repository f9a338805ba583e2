# The shared test meshes (../shared/data/meshes) plus the reference code's e547 example, for the
# pipeline's acceptance figures (docs/pipeline.md) and the issue-13 acceptance (README, Table 1):
# the 5 cm default size, E chosen per shape by the material rule; e547 at its own 2.5 cm and E.
# Up axes from the files' conventions (see ../shared/data/meshes/README.md); methods are labels.
defaults:
  material: {E: [5.0e+4, 5.0e+5], nu: 0.45, rho: 1000}   # the material rule (SPEC 2)
  size_m: 0.05
  profile: fast
  task: both
entries:
  - {id: armadillo, method: scan, path: ../../shared/data/meshes/armadillo.obj, up: y}
  - {id: bean_flower, method: plant, path: ../../shared/data/meshes/BeanFlower_open_white.obj}
  - {id: bob, method: toy, path: ../../shared/data/meshes/bob_tri.obj, up: y}
  - {id: human, method: scan, path: ../../shared/data/meshes/human_neutral.obj, up: y}
  - {id: mushroom, method: plant, path: ../../shared/data/meshes/mushroom.obj, up: y}
  - {id: octopus, method: toy, path: ../../shared/data/meshes/octopus-low.mesh}
  - {id: ogre, method: scan, path: ../../shared/data/meshes/ogre.obj, up: y}
  - {id: scorpion, method: toy, path: ../../shared/data/meshes/scorpion_low_resolution.obj, up: y}
  - {id: spot, method: toy, path: ../../shared/data/meshes/spot.obj, up: y}
  - {id: bunny, method: scan, path: ../../shared/data/meshes/stanford-bunny.obj, up: y}
  - {id: chair_triposr, method: TripoSR, path: ../../shared/data/meshes/triposr_chair_mesh.obj,
     image: ../../shared/data/meshes/triposr_chair_input.png}
  - {id: wheat_spike, method: plant, path: ../../shared/data/meshes/WheatSpike.obj}
  - {id: e547, method: PhysComp-example,
     path: ../../shared/data/physcomp_examples/e547b70f8bb549e3ad5cea9a4eed800d/reconstruct_res.veg,
     size_m: 0.025, task: match, material: {E: 5.0e+5}}   # the reference's own E
