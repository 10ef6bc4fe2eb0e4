# Nose A1: the standard Lancelet nose, a Myring ellipsoidal nose (n = 2) with the pitot port.
name: A1
kind: nose
description: standard ellipsoidal nose, pitot port at the tip
diameter: 0.07                # m
geometry:                     # Myring nose (DESIGN.md appendix A)
  length: 0.08                # a, m                                              # assumed
  n: 2.0                      # nose exponent                                     # assumed
  offset: 0.0                 # a_offset, m (tip trim)
mass:
  m: 0.2032                   # kg: 0.99 of the displaced 0.2053 kg                # assumed
  # cg and inertia left out: a uniform solid of the section's shape (CG at its centroid of
  # volume: every section is trimmed on its own, 1% heavy per unit volume, so any list trims)
