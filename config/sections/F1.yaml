# Appendage F1: a cruciform set of fixed stabiliser fins clamped on the tail (an option; the
# Lancelet flies finless). Their terms come from the plant's own fin model (component
# composition, thesis 2.4.3 and 2.5.2), their added mass from fin_added_mass.
name: F1
kind: appendage
description: four fixed stabiliser fins on the tail, 25 cm^2 each
host: tail                    # rides on the tail section of the list; positions from its face
mass:
  m: 0.0                      # kg in water: neutral fins (their weight and buoyancy cancel at
                              # the same point, so neither trims the vehicle); their inertia in
                              # the water is the plant's fin added mass            # assumed
fins:
  - {name: fin_top, position: [0.03, 0.0, 0.055], span_axis: [0.0, 0.0, 1.0],
     normal: [0.0, 1.0, 0.0], area: 0.0025, span: 0.04}
  - {name: fin_bottom, position: [0.03, 0.0, -0.055], span_axis: [0.0, 0.0, -1.0],
     normal: [0.0, 1.0, 0.0], area: 0.0025, span: 0.04}
  - {name: fin_port, position: [0.03, 0.055, 0.0], span_axis: [0.0, 1.0, 0.0],
     normal: [0.0, 0.0, 1.0], area: 0.0025, span: 0.04}
  - {name: fin_starboard, position: [0.03, -0.055, 0.0], span_axis: [0.0, -1.0, 0.0],
     normal: [0.0, 0.0, 1.0], area: 0.0025, span: 0.04}
