# REMUS 100, the validation vehicle: geometry and mass properties from Prestero (2001),
# "Verification of a six-degree of freedom simulation model for the REMUS autonomous
# underwater vehicle", MIT/WHOI MSc thesis, tables 2.1-2.3 and 4.1. Numbers marked `# assumed`
# are not in that source. Units: SI. Frames: body FLU, origin at the CB; earth ENU.
# Fin-deflection signs are FLU (derived, not copied): a positive `rudder` input makes a positive
# (nose-to-port) yaw moment, a positive `elevator` a positive (nose-down) pitch moment, which
# are Prestero's physical senses (his N_uudr < 0, M_uuds < 0 in FRD).
name: remus100
description: REMUS 100 (Prestero 2001), Myring hull, four tail fins, one propeller.

fluid:
  density: 1030.0             # kg/m^3, sea water (Prestero)
  gravity: 9.81               # m/s^2
  kinematic_viscosity: 1.0e-6 # m^2/s (only used for ITTC-57 when C_ss is null)

hull:                         # Myring profile (DESIGN.md appendix A), Prestero table 2.1
  a: 0.191                    # nose length
  a_offset: 0.0165            # nose trim
  b: 0.654                    # parallel mid-body
  c: 0.541                    # tail length
  c_offset: 0.0368            # tail trim
  n: 2.0                      # nose exponent
  theta: 0.436                # tail half-angle, rad
  d: 0.191                    # diameter
  x_cb: 0.611                 # CB aft of the nose, m (Prestero; the profile's centroid is 0.606)
  strips: 40

mass:
  m: 30.51                    # kg (W = 299 N)
  r_G: [0.0, 0.0, -0.0196]    # CG 0.0196 m below the CB, body FLU
  inertia: [0.177, 3.45, 3.45]   # Ixx, Iyy, Izz about the CB, kg m^2
  buoyancy: 306.0             # N (Prestero); the profile alone displaces 320 N

hydrodynamics:
  trim_speed: 1.5             # m/s, Prestero's nominal speed
  added_mass:
    # Prestero's table is plain strip theory: `none` reproduces it for validation; `lamb`
    # applies the elongation correction (lancelet model coefficients prints both)
    elongation_correction: none
  axial:
    C_ss: 3.397e-3            # turbulent skin friction at REMUS Re (Prestero, Hoerner)
  crossflow:
    C_dc: 1.1                 # circular section, subcritical (Prestero, Hoerner)
  body_lift:
    C_ydbeta_per_deg_per_ld: 0.003   # Hoerner; gives C_ydbeta = 1.2 /rad as Prestero
    x_cp: null                # empirical: 0.65 l aft of the nose
  roll:
    K_pp: -1.30e-3            # N m s^2 (Prestero's K_pp)
  scales:
    drag: 1.0
    added_mass: 1.0

# Four tail fins (Prestero table 2.3: S_fin = 6.65e-3 m^2, x_fin = -0.638 m, span 8.57e-2 m).
# position: centre of pressure, radius = hull radius at the fin (0.046 m) + 0.45 span # assumed
appendages:
  - {name: fin_upper, type: fin, position: [-0.638, 0.0, 0.0846], span_axis: [0, 0, 1],
     normal: [0, 1, 0], area: 6.65e-3, span: 8.57e-2, C_D0: 0.01, C_D90: 0.56,
     actuator: rudder, deflection_sign: -1, max_deflection: 0.35}
  - {name: fin_lower, type: fin, position: [-0.638, 0.0, -0.0846], span_axis: [0, 0, -1],
     normal: [0, 1, 0], area: 6.65e-3, span: 8.57e-2, C_D0: 0.01, C_D90: 0.56,
     actuator: rudder, deflection_sign: 1, max_deflection: 0.35}
  - {name: fin_port, type: fin, position: [-0.638, 0.0846, 0.0], span_axis: [0, 1, 0],
     normal: [0, 0, 1], area: 6.65e-3, span: 8.57e-2, C_D0: 0.01, C_D90: 0.56,
     actuator: elevator, deflection_sign: -1, max_deflection: 0.35}
  - {name: fin_starboard, type: fin, position: [-0.638, -0.0846, 0.0], span_axis: [0, -1, 0],
     normal: [0, 0, 1], area: 6.65e-3, span: 8.57e-2, C_D0: 0.01, C_D90: 0.56,
     actuator: elevator, deflection_sign: 1, max_deflection: 0.35}
# C_D0 0.01: fin profile drag # assumed; C_D90 0.56: Prestero's fin crossflow coefficient;
# max_deflection 0.35 rad (20 deg) # assumed

thrusters:
  units:
    - name: propeller
      type: propeller
      position: [-0.73, 0.0, 0.0]      # just aft of the tail cone                  # assumed
      direction: [1.0, 0.0, 0.0]
      nozzle_area: 1.53e-2    # m^2, 5.5 in propeller disc (pump power only)           # assumed
      # inflow law K_T(J) linear: T = F0 (1 - u_in / V0), V0 = zero_thrust_speed sqrt(F0 / 20 N).
      # One point sets it: full duty (20 N static) cruises at Prestero's 1.5 m/s, where the
      # thrust equals the axial drag, 1.62 kg/m * 1.5^2 = 3.65 N: 20 (1 - 1.5 / V0) = 3.65.
      zero_thrust_speed: 1.84 # m/s                                                 # assumed
      time_constant: 0.1      # s                                                   # assumed
      deadband: 0.03          # duty fraction                                       # assumed
      gain: 1.0
      nominal_voltage: 30.0   # V                                                   # assumed
      reaction_torque: -0.1407   # N m per N: Prestero K_prop / X_prop = -0.543 / 3.86
      curve:                  # duty -> static thrust, N                           # assumed
        forward: [[0.03, 0.0], [0.2, 1.0], [0.4, 3.6], [0.6, 7.8], [0.8, 13.5], [1.0, 20.0]]  # assumed
        reverse: [[0.03, 0.0], [0.2, 0.5], [0.4, 1.8], [0.6, 3.9], [0.8, 6.8], [1.0, 10.0]]   # assumed

environment:
  current: [0.0, 0.0, 0.0]
  supply_voltage: 30.0        # V                                                   # assumed
  atmospheric_pressure: 101325.0
  magnetic_field: [0.0, 2.0e-5, -4.0e-5]

sensors:                      # datasheet-style models (sensors/); noise densities per sqrt(Hz)
  link_latency: 0.002         # s, sensor board -> main board                   # assumed
  static_port:                # absolute pressure, Pa
    position: [0.20, 0.0, 0.0955]  # top of the mid-body  # assumed
    rate: 50.0
    noise_density: 3.0        # Pa/sqrt(Hz)                                     # assumed
    bias: 0.0                 # Pa
    bias_random_walk: 0.1     # Pa/sqrt(s)                                      # assumed
    scale_error: 0.0
    resolution: 1.0           # Pa
  pitot_port:                 # total pressure at the nose, Pa
    position: [0.611, 0.0, 0.0]   # nose tip
    rate: 50.0
    noise_density: 3.0
    bias: 0.0
    bias_random_walk: 0.1
    scale_error: 0.0
    resolution: 1.0
  gyro:                       # rad/s
    rate: 100.0
    noise_density: 2.6e-4     # rad/s/sqrt(Hz) (0.015 deg/s/sqrt(Hz), MPU-class) # assumed
    bias: [0.002, -0.001, 0.0015]   # rad/s turn-on bias                         # assumed
    bias_random_walk: 2.0e-5  # rad/s/sqrt(s)                                   # assumed
    scale_error: 0.002
    resolution: 1.07e-3       # rad/s per LSB (+-2000 deg/s, 16 bit)
    range: 34.9
  accelerometer:              # specific force, m/s^2
    rate: 100.0
    noise_density: 2.0e-3     # m/s^2/sqrt(Hz) (200 ug/sqrt(Hz))                 # assumed
    bias: [0.02, -0.015, 0.03]
    bias_random_walk: 1.0e-4
    scale_error: 0.003
    resolution: 5.99e-4       # m/s^2 per LSB (+-2 g, 16 bit)
    range: 19.6
  magnetometer:               # T
    rate: 50.0
    noise_density: 4.0e-8     # T/sqrt(Hz)                                      # assumed
    bias: [1.0e-7, -5.0e-8, 8.0e-8]   # residual hard-iron after calibration    # assumed
    bias_random_walk: 0.0
    scale_error: 0.005
    resolution: 1.5e-7
    range: 4.9e-3
  attitude:                   # stand-in attitude sensor until the estimator runs (rad)
    rate: 50.0
    noise: 0.005              # rad, white, per axis                           # assumed
