# Tail B1: the standard Lancelet tail, a Myring cubic tail carrying the four jet drives.
name: B1
kind: tail
description: standard tail, theta 0.30 rad, four jets at 90 degrees
diameter: 0.07
geometry:                     # Myring tail (DESIGN.md appendix A)
  length: 0.12                # c, m                                              # assumed
  theta: 0.30                 # tail half-angle, rad                              # assumed
  offset: 0.0                 # c_offset, m
mass:
  m: 0.2047                   # kg: 0.99 of the displaced 0.2068 kg                # assumed
  # cg and inertia left out: a uniform solid of the section's shape (CG at its centroid of
  # volume: every section is trimmed on its own, 1% heavy per unit volume, so any list trims)
thrusters:                    # nozzle outlets, `position` [s from the forward face, y, z], m
  - {name: jet1, position: [0.07, 0.0, 0.03], direction: [1.0, 0.0, 0.0]}     # top
  - {name: jet2, position: [0.07, 0.03, 0.0], direction: [1.0, 0.0, 0.0]}     # port
  - {name: jet3, position: [0.07, 0.0, -0.03], direction: [1.0, 0.0, 0.0]}    # bottom
  - {name: jet4, position: [0.07, -0.03, 0.0], direction: [1.0, 0.0, 0.0]}    # starboard
