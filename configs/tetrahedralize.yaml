# Resolution profiles of `physcomp tetrahedralize --resolution NAME` (fields of
# physcomp.mesh.tetrahedralize.TetrahedralizeSettings; unset fields keep their defaults,
# which are the `paper` profile).
#
# The mesher works in the unit frame (longest bounding-box side 1), so nothing depends on
# the absolute size. edge_length_fac, epsilon and interior_edge_fac are RELATIVE to the
# bounding-box diagonal of the prepared surface (about 1.4-1.7 for a unit longest side):
# edge_length_fac is the target boundary edge length, epsilon how far the boundary may
# stray from the (repaired) input (MMG's Hausdorff bound; fTetWild's envelope when it is
# the mesher), interior_edge_fac the largest interior edge. min_thickness is RELATIVE to
# the longest side: sheets and thin parts are thickened to it. grid_cells (cells along the
# longest side) sets the resolution of the winding-number isosurface that repairs open or
# self-intersecting inputs; keep 1/grid_cells below about min_thickness / 1.4 so that
# thickened parts show on the grid. Measured trade: docs/tetrahedralize.md.
profiles:
  fast:
    edge_length_fac: 0.1
    epsilon: 6.0e-3
    interior_edge_fac: 0.15
    grid_cells: 128
    min_thickness: 0.012
    max_grid_cells: 1.0e6
    remesh_attempts: 2
    num_opt_iter: 40
  paper:
    edge_length_fac: 0.05
    epsilon: 4.0e-3
    grid_cells: 256
    min_thickness: 0.005
  fine:
    edge_length_fac: 0.03
    epsilon: 2.0e-3
    interior_edge_fac: 0.06
    grid_cells: 384
    min_thickness: 0.003
    max_grid_cells: 1.0e6
