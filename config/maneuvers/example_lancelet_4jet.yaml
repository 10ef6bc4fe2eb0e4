# A user manoeuvre for lancelet_4jet: timed commands (lancelet trial --maneuver FILE).
# Each step sets the listed actuators from its time t (s) on; unlisted ones keep their value
# (0 before the first step). `ramp: true` goes linearly from the previous step to this one.
# Thruster commands are duty fractions in [-1, 1]; fin inputs (REMUS) are radians.
# This one: gentle surge, a yaw kick with the side jets (jet2 port, jet4 starboard), stop.
name: example_lancelet_4jet
duration: 16.0            # s
initial_depth: 2.0        # m
steps:
  - {t: 0.0, cmd: {jet1: 0.0, jet2: 0.0, jet3: 0.0, jet4: 0.0}}
  - {t: 3.0, cmd: {jet1: 0.2, jet2: 0.2, jet3: 0.2, jet4: 0.2}, ramp: true}
  - {t: 6.0, cmd: {jet2: 0.1, jet4: 0.35}}        # starboard jet harder: nose to port (+yaw)
  - {t: 8.0, cmd: {jet2: 0.2, jet4: 0.2}}
  - {t: 11.0, cmd: {jet1: 0.0, jet2: 0.0, jet3: 0.0, jet4: 0.0}, ramp: true}
