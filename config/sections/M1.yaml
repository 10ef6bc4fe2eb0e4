# Mid-body M1: the main hull module, battery and main board (the Lancelet's pressure hull).
name: M1
kind: mid
description: main module, battery low in the hull
diameter: 0.07
geometry:
  length: 0.30                # m                                                 # assumed
mass:
  m: 1.1430                   # kg: 0.99 of the displaced 1.1545 kg                # assumed
  cg: [0.15, 0.0, -0.003]     # [s from the forward face, y, z], m: mid-length, battery low # assumed
  inertia: [7.0e-4, 8.9e-3, 8.9e-3]     # about its own CG, kg m^2 (about a solid cylinder) # assumed
