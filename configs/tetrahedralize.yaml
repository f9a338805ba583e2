# Resolution profiles of `physcomp tetrahedralize --resolution NAME` (fields of
# physcomp.mesh.tetrahedralize.TetrahedralizeSettings; unset fields keep their defaults,
# which are the `paper` profile).
#
# edge_length_fac and epsilon are RELATIVE to the diagonal of the bounding box of the
# surface given to fTetWild (about 1.4-1.7 m for a shape normalized to a 1 m longest
# side): edge_length_fac is the target tet edge length, epsilon the envelope, i.e. how
# far the output boundary may stray from the input. min_thickness is RELATIVE to the
# longest bounding-box side: open sheets and parts thinner than it are thickened to it
# (keep it above about 2 * epsilon * diagonal / side, or fTetWild's envelope may
# swallow them). Measured trade: docs/tetrahedralize.md.
profiles:
  fast:
    edge_length_fac: 0.1
    epsilon: 5.0e-3
    num_opt_iter: 40
    min_thickness: 0.012
  paper:
    edge_length_fac: 0.05
    epsilon: 2.0e-3
    min_thickness: 0.005
  fine:
    edge_length_fac: 0.03
    epsilon: 1.0e-3
    min_thickness: 0.003
