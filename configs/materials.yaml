# Material presets: E [Pa], nu [-], rho [kg/m^3]. Values are typical figures from manufacturers'
# data sheets and handbooks; real batches vary, so treat them as starting points.
presets:
  default:            # SPEC default; the paper's matching example
    E: 5.0e5
    nu: 0.45
    rho: 1000
    source: "SPEC section 2 / paper appendix D (E 5e5 Pa, nu 0.45, rho 1000)"
  soft:               # the paper's soft setting
    E: 5.0e4
    nu: 0.45
    rho: 1000
    source: "paper appendix D (E 5e4 Pa for shapes too soft at 5e5)"
  rubber:             # silicone / natural rubber, shore ~40A
    E: 1.5e6
    nu: 0.49
    rho: 1100
    source: "Ashby, Materials Selection in Mechanical Design (elastomers 1-5 MPa, nu ~0.49)"
  flexible-resin:     # Formlabs Flexible 80A (paper appendix E prints)
    E: 3.0e6
    nu: 0.45
    rho: 1150
    source: "paper appendix E: Flexible 80A, tensile modulus < 3 MPa"
  soft-plastic:       # LDPE-like
    E: 2.0e8
    nu: 0.42
    rho: 920
    source: "Ashby: low-density polyethylene 0.1-0.3 GPa"
  plastic:            # PLA, as printed
    E: 3.5e9
    nu: 0.36
    rho: 1240
    source: "NatureWorks Ingeo 4043D data sheet: tensile modulus 3.6 GPa; density 1.24 g/cm^3"
  pla:
    E: 3.5e9
    nu: 0.36
    rho: 1240
    source: "as plastic"
  resin:              # Formlabs White Resin V4, green state (paper appendix E)
    E: 1.6e9
    nu: 0.35
    rho: 1180
    source: "paper appendix E: White Resin V4, tensile modulus 1.6 GPa"
  stiff:              # the reference code's standing example
    E: 1.0e8
    nu: 0.45
    rho: 1000
    source: "reference code stabilize() example (E 1e8 Pa)"
