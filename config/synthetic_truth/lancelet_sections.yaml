# SYNTHETIC TRUTH for `lancelet model compose --report` (thesis 5.6, tables 5.8 and 5.9).
#
# The hidden per-section corrections that the synthetic trials of the report are made with:
# truth = the sections' geometry coefficients (lancelet_ros/modular/sections.py) + these. They
# stand for what the empirical formulas miss (nose-body interference, a tail's separated flow,
# a joint's extra drag). Only the report's experiment (lancelet_ros/cli/compose_report.py) and
# the tests read this file; lancelet_ros/modular/ never does (a test checks it), and the
# identification sees only the trials made from it. Fixed once: do not tune it to the results.
#
# Per section, in the normal-force axes of lancelet_ros/modular/axes.py (A_f = pi d^2/4, d):
#   normal_force: {C_N_alpha: K, at: S}  a normal-force slope K acting S m aft of the section's
#                                        joint (nose: its aft face; others: the forward face)
#   C_m_q: pitch damping about the joint that no normal force carries (separated wake)
#   C_A0:  zero-lift drag
# joint: per joint between two hull sections.
sections:
  A1:   # ellipsoidal nose: its normal force carries over onto the body just behind it
    normal_force: {C_N_alpha: 0.25, at: 0.035}
    C_m_q: 0.0
    C_A0: 0.004
  A2:   # blunt long nose: more carry-over, further aft, and a little pressure drag
    normal_force: {C_N_alpha: 0.30, at: 0.042}
    C_m_q: 0.0
    C_A0: 0.008
  M1:   # the cylinder's crossflow lift at these Reynolds numbers is above Hoerner's
    normal_force: {C_N_alpha: 0.15, at: 0.15}
    C_m_q: -0.5
    C_A0: 0.006
  P1:
    normal_force: {C_N_alpha: 0.05, at: 0.05}
    C_m_q: -0.15
    C_A0: 0.002
  B1:   # theta 0.30 boat-tail: the flow separates on its aft part and loses the tail's
        # (negative, potential) normal force there; the separated wake damps pitch
    normal_force: {C_N_alpha: 0.60, at: 0.072}
    C_m_q: -1.0
    C_A0: 0.015
  B2:   # theta 0.50: separates earlier and more
    normal_force: {C_N_alpha: 0.75, at: 0.054}
    C_m_q: -1.2
    C_A0: 0.025
joint:
  C_A0: 0.003
