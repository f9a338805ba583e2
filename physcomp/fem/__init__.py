"""The FEM core: material, elements, assembly, linear solvers, scene and the static problem."""
