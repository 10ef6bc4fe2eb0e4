# Defaults of estimator_node's parameters (the node's ParamSpec table describes each: unit, range).
# Same layout as `--ros-args --params-file`; a key the node does not declare is an error.
estimator_node:
  ros__parameters:
    # on the plant's /clock (sim time), as in `lancelet sim` and `lancelet launch`; a node
    # started by hand beside plant_node needs it too. false (-p use_sim_time:=false): the
    # wall clock, for a real vehicle or a plant with drive clock
    use_sim_time: true
    # vehicle file (name in config/vehicles or a path): gravity, magnetic field, atmosphere, port positions, sensor noise and rates
    vehicle: lancelet_4jet
    # attitude filter: accelerometer (tilt) correction gain (1/s)
    kp_acc: 2.0
    # attitude filter: magnetometer (heading) correction gain (1/s)
    kp_mag: 1.0
    # attitude filter: gyro bias integral gain (1/s^2)
    ki: 0.08
    # apparent linear acceleration (g) below which the accelerometer has full weight
    acc_gate_low: 0.0075
    # apparent linear acceleration (g) above which the accelerometer is ignored (> acc_gate_low)
    acc_gate_high: 0.015
    # accelerometer rejected this long (s): trusted again
    recovery_time: 10.0
    # boosted gains for this long after the start (s)
    startup_time: 3.0
    # gain boost factor during start-up (1)
    startup_gain: 5.0
    # start-up boost only at rest: body rate above this (rad/s) ends it
    rest_rate: 0.2
    # largest gyro bias estimate (rad/s)
    bias_limit: 0.1
    # take the hull acceleration (surge model on motor/duty, pitot speed, depth rate) out of the accelerometer before it corrects the tilt
    attitude_aiding: true
    # commanded duties older than this count as zero (s)
    duty_timeout: 0.5
    # depth filter: white vertical acceleration spectral density ((m/s^2)^2/Hz)
    depth_accel_psd: 0.05
    # depth filter: innovation gate (standard deviations) against pressure spikes
    depth_gate: 4.0
    # depth filter: rejections in a row before a jump is believed
    depth_max_rejections: 25
    # pitot speed: first-order smoothing time constant (s)
    speed_tau: 0.3
    # orientation covariance: roll and pitch standard deviation reported (rad; 1 degree, the benchmark bound)
    tilt_stddev: 0.0175
    # orientation covariance: yaw standard deviation reported (rad; 3 degrees, the benchmark bound)
    yaw_stddev: 0.0524
    # pitot surge speed model error (m/s), combined with the pressure-noise and tilt part that grows near zero speed
    speed_stddev: 0.05
    # prior standard deviation of the body sway and heave speed (m/s)
    lateral_speed_stddev: 0.3
    # IMU samples further apart than this count as a gap; no IMU for this long is stale (s)
    imu_timeout: 0.1
    # magnetometer sample older than this is not used (s)
    mag_timeout: 0.5
    # depth / speed older than this is published as NaN (s)
    pressure_timeout: 0.5
    # period of the node's /diagnostics status (s)
    diagnostics_period: 1.0
    # prefix of every frame id the node writes and of its /diagnostics names (e.g. 'auv1/');
    # empty: from the node's namespace ('/auv1' -> 'auv1/'), none at the root (nodes.frames)
    frame_prefix: ''
