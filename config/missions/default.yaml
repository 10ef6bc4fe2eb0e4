# The default mission: what the Lancelet can do (issue 3, thesis 3.5). `lancelet sim` runs it.
# Keys: lancelet_ros/control/mission.py. Angles in degrees here; pitch positive nose DOWN
# (REP-103 FLU/ENU), so -90 is nose up vertical; heading is ENU yaw, counter-clockwise from east.
name: default
description: >-
  Dive to 1 m and hold it on a heading, turn in place 180 degrees, recover the depth, surge
  to 0.65 m/s and back to 0.3 m/s with depth and heading held, then pitch in place nose up
  and climb vertically to the surface. (The field trial's open-loop surge is
  `lancelet trial --maneuver surge`.)
segments:
  - name: dive                        # depth through pitch: the jets only push along the hull
    setpoint: {depth: 1.0, heading_deg: 0.0, speed: 0.3}
    until: {depth_within: 0.05, for: 5.0}
    timeout: 90
  - name: hold_heading
    setpoint: {depth: 1.0, heading_change_deg: 0.0, speed: 0.3}
    duration: 20
  - name: turn_in_place               # differential side jets, no forward speed
    setpoint: {pitch_deg: 0.0, heading_change_deg: 180.0, speed: 0.0}
    until: {heading_within_deg: 5.0, for: 2.0}
    timeout: 40
  - name: recover_depth
    setpoint: {depth: 1.0, heading_change_deg: 0.0, speed: 0.3}
    until: {depth_within: 0.1, for: 3.0}
    timeout: 60
  - name: surge                       # closed loop: speed step up, depth and heading held
    setpoint: {depth: 1.0, heading_change_deg: 0.0, speed: 0.65}
    duration: 20                      # the reference ramps up in 5.5 s (Munk moment)
  - name: slow_down                   # and back down to cruise (the speed loop brakes)
    setpoint: {depth: 1.0, heading_change_deg: 0.0, speed: 0.3}
    until: {speed_within: 0.05, depth_within: 0.05, for: 3.0}
    timeout: 30
  - name: pitch_in_place_and_surface  # nose up in place, then all jets forward to the surface
    maneuver: {name: pitch_in_place, duration: 60}
  - name: surfaced                    # motors off; done once it floats at the surface
    setpoint: {}
    until: {depth_above: 0.15, for: 3.0}
    timeout: 30
