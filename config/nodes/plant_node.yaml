# Defaults of plant_node's parameters (lancelet_ros/nodes/plant_node.py, PARAMS; the node's
# descriptors give unit and range). Same layout as `--ros-args --params-file`; a key the
# node does not declare is an error.
plant_node:
  ros__parameters:
    # vehicle file (name in config/vehicles or a path)
    vehicle: lancelet_4jet
    # effects that make the truth differ from the file, in the --inject vocabulary (lancelet_ros.gap.effects), e.g. 'buoyancy_offset=0.05'; sensor_* effects are for sensor_board_node and ignored here
    inject: []
    # fixed internal integration step (s)
    step: 0.005
    # rate of the truth topics (Hz); a whole number of steps per message
    truth_rate: 200.0
    # initial depth of the CB (m, positive down)
    initial_depth: 0.0
    # initial roll, pitch, yaw, ZYX, ENU/FLU (rad)
    initial_rpy: [0.0, 0.0, 0.0]
    # who advances the plant: sim (owns sim time, publishes /clock), clock (follows the node clock), external (step() called by the owner)
    drive: sim
    # drive sim: sim seconds per wall second
    real_time_factor: 1.0
    # emulated board's own watchdog: zero duty when no valid MOTOR_COMMAND arrived for this long (s)
    board_watchdog_timeout: 0.2
    # pump speed at full duty and nominal voltage (rpm)
    pump_max_speed: 10000.0
    # electrical to jet power efficiency of a pump (1)
    pump_efficiency: 0.3
    # fault bits the emulated board reports per jet (canbus Fault: 1 overcurrent, 2 undervoltage, 4 overtemperature, 8 stall); [] none. A jet with a fault is not driven. Settable at run time to test failsafes
    motor_faults: []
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
