# Defaults of motor_driver_node's parameters (lancelet_ros/nodes/motor_driver_node.py, PARAMS; the node's
# descriptors give unit and range). Same layout as `--ros-args --params-file`; a key the
# node does not declare is an error.
motor_driver_node:
  ros__parameters:
    # on the plant's /clock (sim time), as in `lancelet sim` and `lancelet launch`; a node
    # started by hand beside plant_node needs it too. false (-p use_sim_time:=false): the
    # wall clock, for a real vehicle or a plant with drive clock
    use_sim_time: true
    # vehicle file (name in config/vehicles or a path): jet names and count
    vehicle: lancelet_4jet
    # jet names in thruster order; [] = the vehicle file's
    jet_names: []
    # number of jets (3 or 4); 0 = as many as jet_names / the vehicle
    n_jets: 0
    # zero duty when no valid motor/duty arrived for this long (s)
    watchdog_timeout: 0.2
    # MOTOR_COMMAND frame rate and bus timer rate (Hz); the DBC cycle time is 20 ms
    command_rate: 50.0
    # a jet whose status frames stop for this long is reported STATUS_LOST (s)
    status_timeout: 0.1
    # python-can interface: socketcan for vcan0/can0 (hardware in the loop), virtual for in-process runs and tests
    interface: socketcan
    # CAN channel (vcan0, can0; any name for virtual)
    channel: vcan0
    # bit rate (bit/s); 0: leave it to the interface (SocketCAN: set it with ip link, docs/can.md)
    bitrate: 0
    # first wait before reopening a failed bus (s), doubled after each failed reopen
    reopen_backoff: 1.0
    # longest wait between reopen attempts (s)
    reopen_backoff_max: 16.0
    # CAN database; '' = config/lancelet_motor.dbc
    dbc: ''
    # period of the node's /diagnostics status (s)
    diagnostics_period: 1.0
    # prefix of every frame id the node writes and of its /diagnostics names (e.g. 'auv1/');
    # empty: from the node's namespace ('/auv1' -> 'auv1/'), none at the root (nodes.frames)
    frame_prefix: ''
