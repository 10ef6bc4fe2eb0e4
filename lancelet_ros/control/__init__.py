"""Main control loop core (DESIGN.md 4), ROS-free.

setpoint      Setpoint, Estimate, validation, heading/pitch from the body x axis
controllers   PID, Autopilot (depth through pitch, pitch, heading, speed) -> wrench
allocation    bounded weighted least-squares allocation (active set), JetAllocator -> duty
failsafe      latched trips (stale estimate/setpoint, depth, motor fault, NaN), recovery
mission       mission files (config/missions/), MissionRunner
maneuvers     open-loop field-trial manoeuvres (thesis 3.5)
main_control  MainControl.update(now, estimate, setpoint_override) -> duty, wrench, status
"""
