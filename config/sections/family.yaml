# The Lancelet section family (thesis 5.1, 5.6): what every section of config/sections/ shares.
# A composed vehicle (lancelet model compose, docs/modular.md) takes its fluid, hydrodynamics,
# thruster defaults, environment and sensors from here, and its hull, mass properties,
# thrusters, fins and hull coefficients from the sections.
# Values marked `# assumed` are plausible micro-AUV values (as in config/vehicles/lancelet_4jet.yaml,
# which A1,M1,B1 reproduces in geometry, mass and thrusters).
family: lancelet
diameter: 0.07                # m, every hull section's: the reference length of the coefficients
reference:
  speed: 1.0                  # m/s: trim speed (C_f's Reynolds number, the derivative table)
  length: 0.50                # m: nominal length of the family (C_f and Myring's form factor)

fluid:
  density: 1000.0             # kg/m^3, fresh-water tank                        # assumed
  gravity: 9.81
  kinematic_viscosity: 1.0e-6

hull:
  strips: 40                  # hull strips for added mass and damping

hydrodynamics:
  added_mass:
    elongation_correction: pabst
  axial:
    C_ss: null                # skin friction; null: ITTC-57 at the reference speed and length
  crossflow:
    C_dc: 1.1
  body_lift:
    C_ydbeta_per_deg_per_ld: 0.003   # Hoerner; the sections spread it over their planform
    x_cp: null
  roll:
    K_pp: -1.0e-5                                                               # assumed
  scales:
    drag: 1.0
    added_mass: 1.0

thrusters:                    # defaults of every jet; the units sit in the tail sections
  defaults:
    type: jet
    nozzle_area: 2.8e-5                                                         # assumed
    time_constant: 0.15                                                         # assumed
    deadband: 0.08                                                              # assumed
    gain: 1.0
    nominal_voltage: 7.4                                                        # assumed
    reaction_torque: 0.0
    curve:
      forward: [[0.08, 0.0], [0.2, 0.05], [0.4, 0.22], [0.6, 0.48], [0.8, 0.80], [1.0, 1.15]]  # assumed
      reverse: [[0.08, 0.0], [0.2, 0.03], [0.4, 0.13], [0.6, 0.29], [0.8, 0.48], [1.0, 0.69]]  # assumed

environment:
  current: [0.0, 0.0, 0.0]
  supply_voltage: 7.4
  atmospheric_pressure: 101325.0
  magnetic_field: [0.0, 2.0e-5, -4.0e-5]

# the sensor board; pressure ports by `position_from_nose` [m aft of the nose tip, y, z]
# (compose turns it into the body `position`)
sensors:
  link_latency: 0.002
  static_port:
    position_from_nose: [0.15, 0.0, 0.035]   # on top of the hull, 0.15 m from the nose tip
    rate: 50.0
    noise_density: 3.0
    bias: 0.0
    bias_random_walk: 0.1
    scale_error: 0.0
    resolution: 1.0
  pitot_port:
    position_from_nose: [0.0, 0.0, 0.0]      # the nose tip
    rate: 50.0
    noise_density: 3.0
    bias: 0.0
    bias_random_walk: 0.1
    scale_error: 0.0
    resolution: 1.0
  gyro:
    rate: 100.0
    noise_density: 2.6e-4
    bias: [0.002, -0.001, 0.0015]
    bias_random_walk: 2.0e-5
    scale_error: 0.002
    resolution: 1.07e-3
    range: 34.9
  accelerometer:
    rate: 100.0
    noise_density: 2.0e-3
    bias: [0.02, -0.015, 0.03]
    bias_random_walk: 1.0e-4
    scale_error: 0.003
    resolution: 5.99e-4
    range: 19.6
  magnetometer:
    rate: 50.0
    noise_density: 4.0e-8
    bias: [1.0e-7, -5.0e-8, 8.0e-8]
    bias_random_walk: 0.0
    scale_error: 0.005
    resolution: 1.5e-7
    range: 4.9e-3
  attitude:
    rate: 50.0
    noise: 0.005
