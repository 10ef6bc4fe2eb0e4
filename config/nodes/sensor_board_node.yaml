# Defaults of sensor_board_node's parameters (the node's ParamSpec table describes each: unit, range).
# Same layout as `--ros-args --params-file`; a key the node does not declare is an error.
sensor_board_node:
  ros__parameters:
    # on the plant's /clock (sim time), as in `lancelet sim` and `lancelet launch`; a node
    # started by hand beside plant_node needs it too. false (-p use_sim_time:=false): the
    # wall clock, for a real vehicle or a plant with drive clock
    use_sim_time: true
    # vehicle file (name in config/vehicles or a path): sensor specs, rates, link latency, current
    vehicle: lancelet_4jet
    # seed of the sensor noise streams (same seed, same readings)
    seed: 0
    # nu_r from truth/water_velocity (true), or from nu and the vehicle file's current (false)
    water_velocity_from_truth: true
    # truth older than this on the node clock is reported stale (s)
    truth_timeout: 0.5
    # period of the node's /diagnostics status (s)
    diagnostics_period: 1.0
    # prefix of every frame id the node writes and of its /diagnostics names (e.g. 'auv1/');
    # empty: from the node's namespace ('/auv1' -> 'auv1/'), none at the root (nodes.frames)
    frame_prefix: ''
