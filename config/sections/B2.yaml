# Tail B2: a short, steep tail (theta 0.50 rad) with the same four jets: more room inside the
# main module, but a steeper closure where the flow separates (docs/modular.md).
name: B2
kind: tail
description: short steep tail, theta 0.50 rad, four jets at 90 degrees
diameter: 0.07
geometry:
  length: 0.09                # c, m                                              # assumed
  theta: 0.50                 # rad                                               # assumed
  offset: 0.0
mass:
  m: 0.1636                   # kg: 0.99 of the displaced 0.1653 kg                # assumed
  # cg and inertia left out: a uniform solid of the section's shape (CG at its centroid of
  # volume: every section is trimmed on its own, 1% heavy per unit volume, so any list trims)
thrusters:
  - {name: jet1, position: [0.05, 0.0, 0.028], direction: [1.0, 0.0, 0.0]}
  - {name: jet2, position: [0.05, 0.028, 0.0], direction: [1.0, 0.0, 0.0]}
  - {name: jet3, position: [0.05, 0.0, -0.028], direction: [1.0, 0.0, 0.0]}
  - {name: jet4, position: [0.05, -0.028, 0.0], direction: [1.0, 0.0, 0.0]}
