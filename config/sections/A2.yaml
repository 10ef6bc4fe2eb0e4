# Nose A2: a longer, blunter payload nose (n = 3: fuller shoulders for a sonar transducer).
name: A2
kind: nose
description: long blunt nose (n = 3), transducer window
diameter: 0.07
geometry:
  length: 0.11                # a, m                                              # assumed
  n: 3.0                                                                          # assumed
  offset: 0.0
mass:
  m: 0.3098                   # kg: 0.99 of the displaced 0.3129 kg                # assumed
  # cg and inertia left out: a uniform solid of the section's shape (CG at its centroid of
  # volume: every section is trimmed on its own, 1% heavy per unit volume, so any list trims)
