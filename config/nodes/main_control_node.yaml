# Defaults of main_control_node's parameters (lancelet_ros/nodes/main_control_node.py, PARAMS:
# unit and range of each). Same layout as `--ros-args --params-file`; a key the node does not
# declare is an error. Failsafe and setpoint limits are read-only: they change on a restart.
main_control_node:
  ros__parameters:
    # on the plant's /clock (sim time), as in `lancelet sim` and `lancelet launch`; a node
    # started by hand beside plant_node needs it too. false (-p use_sim_time:=false): the
    # wall clock, for a real vehicle or a plant with drive clock
    use_sim_time: true
    # vehicle file (name in config/vehicles or a path): thruster layout and curves for the allocation
    vehicle: lancelet_4jet
    # mission file (name in config/missions or a path); '' = no mission, external setpoints only
    mission: default
    # start the mission at the first control step (else on control/start_mission)
    autostart: true
    # control loop rate (Hz)
    rate: 50.0
    # run each step on the first estimate of its period (least latency); the timer steps when none ran for 1.5 periods
    sync_to_estimate: true
    # failsafe: estimate older than this stops the vehicle (s)
    estimate_timeout: 0.5
    # failsafe: external setpoint older than this stops and surfaces the vehicle (s)
    setpoint_timeout: 2.0
    # failsafe depth limit (m); above setpoint_max_depth
    max_depth: 6.0
    # failsafe: all stop for this long before a powered surfacing (s)
    stop_time: 1.0
    # failsafe: pitch nose up and thrust to the surface where the estimate is still trustworthy
    powered_surface: true
    # failsafe: pitch while surfacing (deg, nose up negative)
    surface_pitch_deg: -40.0
    # failsafe: speed while surfacing (m/s)
    surface_speed: 0.3
    # failsafe: surfaced once the hull's highest point is at or above this depth (m)
    surface_depth: 0.1
    # deepest setpoint accepted (m)
    setpoint_max_depth: 5.0
    # largest |pitch| setpoint accepted (deg)
    setpoint_max_pitch_deg: 90.0
    # fastest forward speed setpoint accepted (m/s)
    setpoint_max_speed: 1.5
    # fastest reverse speed setpoint accepted (m/s)
    setpoint_max_reverse_speed: 0.3
    # motor/state older than this is reported stale on /diagnostics (s)
    motor_state_timeout: 0.5
    # period of the node's /diagnostics status (s)
    diagnostics_period: 1.0
    # prefix of every frame id the node writes and of its /diagnostics names (e.g. 'auv1/');
    # empty: from the node's namespace ('/auv1' -> 'auv1/'), none at the root (nodes.frames)
    frame_prefix: ''
