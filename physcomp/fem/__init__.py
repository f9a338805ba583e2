"""The FEM core: material, elements, kernels, assembly, linear solvers, contact, scene, the
static problem (problem.py), its energy (energy.py) and the Newton solver (newton.py)."""
