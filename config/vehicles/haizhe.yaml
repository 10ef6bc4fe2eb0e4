# Haizhe, a small open-frame four-thruster ("quadrotor-style") AUV: the vehicle of the tank
# trials in ../shared/data/haizhe/ (Ji, D. (2021), "Autonomous Underwater Vehicle Fault Diagnosis
# Dataset", Mendeley Data, V1, doi:10.17632/7rp2pmr6mx.1, CC BY 4.0).
# Its parameters are not published. `# identified`: from the 146 reference/ Normal trials (how:
# in the comment; the analysis and its numbers are in docs/haizhe.md). `# assumed`: a plausible
# value for a vehicle of this kind that the collective-step trials cannot tell. The dev/ and
# blind/ trials were not used for any number here.
# Units: SI. Frames: body FLU with origin at the centre of buoyancy (CB); earth ENU. The Haizhe
# logs are consistent with these axes as they are (docs/haizhe.md, "Sign conventions").
#
# Force scale: a collective step excites heave only through ratios (thrust / damping,
# buoyancy / damping, the emerged height), so the absolute scale of thrust, net buoyancy and
# heave damping rests on the assumed Z_w (and mass); identify them as ratios to it.
name: haizhe
description: Open-frame AUV, four vertical propellers at the corners of a square, floats at rest.

fluid:
  density: 1000.0             # kg/m^3, fresh-water tank                        # assumed
  gravity: 9.81               # m/s^2
  kinematic_viscosity: 1.0e-6 # m^2/s

lumped:                       # hull-less vehicle (lancelet_ros/model/lumped.py), derivatives <= 0
  # B = rho g volume = 36.47 N, W = 29.43 N: B - W = +7.04 N      # identified, see height
  volume: 3.7176e-3           # m^3                                             # identified
  # The level prism of the free-surface model: a floating vehicle sits with (1 - W/B) h = 0.255 m
  # of it above water, and its buoyancy grows linearly as the thrust pushes it under. Identified
  # from the dive: the depth rate peaks at ~0.2 m/s 0.25 s after the step, then falls to the
  # ~0.055 m/s of the submerged descent once the vehicle has gone ~0.25 m down; fitted jointly with
  # the thrust scale and B - W on the ensemble-mean depth of the reference trials (0-4 s, the
  # ~1198 us and the 1236 us groups). An effective height (a slender mast or float above a frame
  # reproduces it; the real shape is unknown), not a dimension of the frame.
  height: 1.3232              # m                                               # identified
  added_mass:                 # X_udot, Y_vdot, Z_wdot, K_pdot, M_qdot, N_rdot   # assumed
    [-1.5, -1.5, -1.5, -0.02, -0.02, -0.01]      # kg, kg m^2: ~half the mass, open frame
  linear_damping:             # X_u, Y_v, Z_w, K_p, M_q, N_r
    # X_u, Y_v: horizontal motion is not logged                                # assumed
    # Z_w: sets the force scale (see the top); larger |Z_w| fits the quick first 0.5 s of the dive
    #      better (depth rms 0.024 / 0.016 / 0.012 m for -10 / -20 / -30): heave time constant
    #      (m - Z_wdot) / |Z_w| = 0.15 s                                      # assumed
    # K_p, M_q: damping ratio ~0.7 of the roll/pitch pendulum (W BG = 0.59 N m/rad) # assumed
    # N_r: identified with the reaction torque from the yaw spin-up of the spinning trials
    [-10.0, -10.0, -30.0, -0.26, -0.26, -0.0408]
  quadratic_damping:          # X_uu, Y_vv, Z_ww, K_pp, M_qq, N_rr
    # Z_ww: the depth curves need none (a free fit drives it to 0); the rest   # assumed
    [-20.0, -20.0, 0.0, -0.01, -0.01, -0.01]

coefficients:
  # pitch moment from heave velocity squared: the mean pitch dips by ~5 deg at 1 s, while the
  # vehicle plunges at ~0.2 m/s, and comes back once the descent slows to ~0.05 m/s; 0 here, for
  # identification to size (a free parameter in `identify`)                    # assumed
  M_ww: 0.0                   # kg

mass:
  m: 3.0                      # kg (3S LiPo, four thrusters, open frame)        # assumed
  # z: CG 0.02 m below the CB (BG) is assumed; x and y put the CG under the CB at the submerged
  # trim of the reference trials (roll +4.3 deg, pitch +0.5 deg, mean over t > 3 s): y_G = z_G
  # tan(roll), x_G = -z_G tan(pitch). The same trim could be a tilted IMU mount: not separable.
  r_G: [0.000175, -0.001504, -0.02]    # m                    # identified (x, y), assumed (z)
  inertia: [0.04, 0.04, 0.06] # Ixx, Iyy, Izz about the CB, kg m^2 (3 kg, 0.3 m square frame) # assumed

hydrodynamics:
  scales:                     # multipliers a candidate unmodelled effect can change
    drag: 1.0
    added_mass: 1.0

thrusters:
  defaults:
    type: propeller
    # direction: positive duty pushes the vehicle down (body -z): every trial dives on the step,
    # and the accelerometer's z (specific force, z up) drops at the step       # identified
    direction: [0.0, 0.0, -1.0]
    nozzle_area: 7.9e-3       # m^2, a 0.1 m propeller disc (pump power only)   # assumed
    # inflow loss T = F0 (1 - u_in / V0): not separable from Z_w in these trials, so it is
    # folded into Z_w and kept small here                                       # assumed
    zero_thrust_speed: 20.0   # m/s
    # motor lag: shorter than the 20 Hz logs resolve (the voltage sag settles within 0.15 s)
    time_constant: 0.1        # s                                               # assumed
    # duty = (pwm - 1100) / 800 (config/trials/haizhe.yaml). Thrust is linear in the pwm over the
    # logged range with its zero at ~1132 us: from the per-trial initial acceleration against the
    # step level (1187-1205 us: slope 1.5 %/us of the 1198 us value) and the 1236 us trials
    deadband: 0.04            # duty                                            # identified
    gain: 1.0                 # thrust multiplier (thrust_loss changes it)
    nominal_voltage: 11.9     # V, the mean battery voltage under load          # identified
    # The yaw spin (all trials spin clockwise seen from above, r < 0, at up to -38 deg/s): a net
    # reaction torque about the thrust direction (body -z), the same for each unit. Alternating
    # propeller senses would cancel it; the net of the four is what a collective step shows, the
    # split between the units is not identifiable from these trials.
    reaction_torque: 0.003838 # N m per N                                       # identified
    curve:
      # per-thruster static thrust, N: 2.17 N at 1198 us (duty 0.1225), 3.42 N at 1236 us,
      # linear 26.3 N per unit duty from the deadband                          # identified
      # (scale: see the top); beyond duty 0.17 (1236 us) a linear extrapolation # assumed
      forward: [[0.04, 0.0], [0.1, 1.578], [0.15, 2.893], [0.2, 4.208], [0.4, 9.468],
                [0.6, 14.728], [0.8, 19.987], [1.0, 25.247]]
      # the ESCs idle at 1100 us and the logs never go below: reverse = forward # assumed
      reverse: [[0.04, 0.0], [0.1, 1.578], [0.15, 2.893], [0.2, 4.208], [0.4, 9.468],
                [0.6, 14.728], [0.8, 19.987], [1.0, 25.247]]
  # Four vertical thrusters at the corners of a square (X layout about the IMU axes), at the CB's
  # height. Which pwm channel drives which corner cannot be read from the logs (all four carry
  # the same value in every trial); the names follow the corners. The damaged propeller of the
  # dev/ PropellerDamage trials tilts the vehicle as a weak front-starboard unit would (thr2).
  units:
    - {name: thr1, position: [0.12, 0.12, 0.0]}     # front, port                  # assumed
    - {name: thr2, position: [0.12, -0.12, 0.0]}    # front, starboard             # assumed
    - {name: thr3, position: [-0.12, -0.12, 0.0]}   # rear, starboard              # assumed
    - {name: thr4, position: [-0.12, 0.12, 0.0]}    # rear, port                   # assumed

environment:
  current: [0.0, 0.0, 0.0]    # m/s, ENU
  supply_voltage: 11.9        # V (11.45-12.1 V over the trials, 0.16 V sag at the step) # identified
  atmospheric_pressure: 101325.0   # Pa
  magnetic_field: [0.0, 2.0e-5, -4.0e-5]   # T, ENU                             # assumed

# What the Haizhe logs at 20 Hz: depth (static port), the IMU's rates and specific force, and the
# onboard filter's roll, pitch, yaw. Noise figures: robust sigma of the second difference of each
# channel over t > 2 s, noise density = sigma / sqrt(rate / 2).
sensors:
  link_latency: 0.0
  static_port:                # absolute pressure, Pa
    position: [0.0, 0.0, 0.0] # at the CB                                       # assumed
    rate: 20.0                # identified
    noise_density: 56.0       # Pa/sqrt(Hz): sigma 0.018 m of depth             # identified
    # the logger tares depth to 0 with the vehicle floating at rest; the model's CB then floats
    # h (W/B - 1/2) = 0.406 m deep, so the reading is offset by -rho g 0.406 m  # identified
    bias: -3984.4             # Pa
    bias_random_walk: 0.0
    scale_error: 0.0
    # one raw count is 1/106 m (depth = (press - press at the surface) / 106.0, residual 3 mm =
    # the 0.01 m rounding of the depth column)                                  # identified
    resolution: 92.5          # Pa
  gyro:                       # rad/s
    rate: 20.0
    noise_density: 5.5e-3     # rad/s/sqrt(Hz): sigma 1.0 deg/s (roll, yaw; 3.8 deg/s pitch) # identified
    bias: [0.0, 0.0, 0.0]     # idle rates within 0.05 deg/s of 0                # identified
    bias_random_walk: 0.0
    scale_error: 0.0
    resolution: 1.745e-3      # rad/s: the logs' 0.1 deg/s                      # identified
    range: 34.9               # assumed
  accelerometer:              # specific force, m/s^2, z up: +8.69 at rest       # identified
    rate: 20.0
    # under thrust the propellers' vibration, aliased at 20 Hz, gives sigma 3-7 m/s^2 per axis:
    # the channel carries almost no information about the motion              # identified
    noise_density: 1.6        # m/s^2/sqrt(Hz)
    bias: [0.0, 0.0, 0.0]
    bias_random_walk: 0.0
    scale_error: -0.114       # |a| = 8.69 m/s^2 at rest, not 9.81             # identified
    resolution: 0.01          # m/s^2: the logs' 0.01                           # identified
    range: 19.6               # m/s^2: a_x and a_z clip at +-19.6 (2 g)         # identified
  attitude:                   # the onboard filter's roll, pitch, yaw (rad)
    rate: 20.0
    noise: 0.0025             # rad: sigma 0.14 deg roll (0.28 deg pitch)       # identified

# Parameters a calibration fits from reference/ trials by default (lancelet identify):
# thrust scale and net buoyancy (the submerged descent rate), the free-surface height (the
# first 0.25 m), the tare (the float depth moves with the two), the yaw spin, the trim, the pitch
# dip. Z_w is left out: with the thrust gain and B - W it is only identifiable as a ratio.
identify:
  - thrusters.defaults.gain
  - mass.buoyancy_offset
  - lumped.height
  - sensors.static_port.bias
  - thrusters.defaults.reaction_torque
  - lumped.linear_damping.5
  - mass.r_G.0
  - mass.r_G.1
  - coefficients.M_ww
