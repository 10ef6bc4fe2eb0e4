# Lancelet micro AUV, three jet drives at 120 degrees, one at the top (thesis 3.1.2).
# Same hull and other values as lancelet_4jet.yaml, except x_cb: put at the
# profile's centroid of volume (0.2306 m; 4-jet file has 0.25) and the jets moved with it.
# The thesis's numbers are not in the excerpt we have: every value marked `# assumed` is a
# plausible micro-AUV value chosen by us, to be replaced by identification (lancelet identify).
# Units: SI. Frames: body FLU with origin at the centre of buoyancy (CB); earth ENU.
name: lancelet_3jet
description: Finless Myring hull, three reversible water-jet pumps at 120 degrees.

fluid:
  density: 1000.0             # kg/m^3, fresh-water tank                        # assumed
  gravity: 9.81               # m/s^2
  kinematic_viscosity: 1.0e-6 # m^2/s, water at 20 C

hull:                         # Myring profile (DESIGN.md appendix A), metres, radians
  a: 0.08                     # nose length                                     # assumed
  a_offset: 0.0
  b: 0.30                     # parallel mid-body                               # assumed
  c: 0.12                     # tail length                                     # assumed
  c_offset: 0.0
  n: 2.0                      # nose exponent                                   # assumed
  theta: 0.30                 # tail half-angle, rad                            # assumed
  d: 0.07                     # diameter                                        # assumed
  x_cb: 0.2306                # CB aft of the nose tip = centroid of the profile, m
  strips: 40                  # hull strips for added mass and damping

mass:
  m: 1.55                     # kg; B = rho V g = 15.37 N, so B - W = +0.16 N   # assumed
  r_G: [0.0, 0.0, -0.002]     # CG 2 mm below CB: jets can out-pitch W BG at 90 deg # assumed
  inertia: [1.0e-3, 3.0e-2, 3.0e-2]   # Ixx, Iyy, Izz about the CB, kg m^2      # assumed
  # buoyancy: optional, N; default rho * V_hull * g (+ appendage volumes)

hydrodynamics:
  trim_speed: 0.5             # m/s, cruise                                     # assumed
  added_mass:
    elongation_correction: lamb    # pabst | lamb | none (pabst uses lamb: docs/model.md)
  axial:
    C_ss: null                # skin friction; null: ITTC-57 at the trim speed
  crossflow:
    C_dc: 1.1                 # crossflow drag of a circular section, subcritical
  body_lift:
    C_ydbeta_per_deg_per_ld: 0.003   # Hoerner: C_ydbeta ~ 0.003 (l/d) per degree
    x_cp: null                # centre of pressure, m from CB (body x); null: empirical
  roll:
    K_pp: -1.0e-5             # roll damping, N m s^2 (skin friction, small)    # assumed
  scales:                     # multipliers a candidate unmodelled effect can change
    drag: 1.0
    added_mass: 1.0

appendages: []                # finless

thrusters:                    # jets: nozzle outlet position, unit thrust direction
  defaults:
    type: jet
    nozzle_area: 2.8e-5       # m^2 (6 mm nozzle)                               # assumed
    time_constant: 0.15       # s, motor + pump first-order lag                 # assumed
    deadband: 0.08            # duty fraction                                   # assumed
    gain: 1.0                 # thrust multiplier (thrust_loss changes it)
    nominal_voltage: 7.4      # V, thrust scales with (V / V_nom)^2             # assumed
    reaction_torque: 0.0      # N m per N of thrust about its own axis          # assumed
    curve:                    # measured-style duty -> static thrust (N), thesis fig 3.12-3.15
      forward: [[0.08, 0.0], [0.2, 0.05], [0.4, 0.22], [0.6, 0.48], [0.8, 0.80], [1.0, 1.15]]  # assumed
      reverse: [[0.08, 0.0], [0.2, 0.03], [0.4, 0.13], [0.6, 0.29], [0.8, 0.48], [1.0, 0.69]]  # assumed
  units:                      # nozzles 0.45 m aft of the nose, 0.03 m off the axis  # assumed
    - {name: jet1, position: [-0.2194, 0.0, 0.03], direction: [1.0, 0.0, 0.0]}         # top
    - {name: jet2, position: [-0.2194, 0.025981, -0.015], direction: [1.0, 0.0, 0.0]}  # port, lower
    - {name: jet3, position: [-0.2194, -0.025981, -0.015], direction: [1.0, 0.0, 0.0]} # starboard, lower

environment:
  current: [0.0, 0.0, 0.0]    # m/s, ENU
  supply_voltage: 7.4         # V
  atmospheric_pressure: 101325.0   # Pa
  magnetic_field: [0.0, 2.0e-5, -4.0e-5]   # T, ENU (north and down, mid latitude)

sensors:                      # datasheet-style models (sensors/); noise densities per sqrt(Hz)
  link_latency: 0.002         # s, sensor board -> main board                   # assumed
  static_port:                # absolute pressure, Pa
    position: [0.0806, 0.0, 0.035]
    rate: 50.0
    noise_density: 3.0        # Pa/sqrt(Hz)                                     # assumed
    bias: 0.0                 # Pa
    bias_random_walk: 0.1     # Pa/sqrt(s)                                      # assumed
    scale_error: 0.0
    resolution: 1.0           # Pa
  pitot_port:                 # total pressure at the nose, Pa
    position: [0.2306, 0.0, 0.0]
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
