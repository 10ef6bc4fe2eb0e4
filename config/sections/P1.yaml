# Mid-body P1: a payload module (sensor bay) to insert between the nose and the main module.
name: P1
kind: mid
description: payload module, 0.10 m sensor bay
diameter: 0.07
geometry:
  length: 0.10                                                                    # assumed
mass:
  m: 0.3810                   # kg: 0.99 of the displaced 0.3848 kg                # assumed
  # cg and inertia left out: a uniform solid of the section's shape (CG at its centroid of
  # volume: every section is trimmed on its own, 1% heavy per unit volume, so any list trims)
