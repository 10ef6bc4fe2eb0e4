# Column map: the Haizhe AUV tank trials (Ji, D. (2021), "Autonomous Underwater Vehicle Fault
# Diagnosis Dataset", Mendeley Data, V1, doi:10.17632/7rp2pmr6mx.1, CC BY 4.0) -> the trial
# vocabulary (lancelet_ros/trials/column_map.py for the format).
#
#   read_trial('Normal_3.csv', column_map='haizhe')
#
# Rows every 0.05 s; the four pwm columns carry one collective command (1100 us idle, then a
# step to 1180-1238 us).
#
# Sign conventions, checked on the 146 reference/ trials (a one-off analysis; the numbers are
# its results) and kept as they are: every sign +1.
# - Accelerometer = specific force, z up: at rest (pwm 1100) a_z = +8.66 m/s^2 (median; FRD
#   with specific force would read -g). a_x and a_y follow the FLU/ZYX gravity terms
#   f = g [-sin(pitch), sin(roll) cos(pitch), cos(roll) cos(pitch)]: each trial's mean a_x on
#   its mean -g sin(pitch) has slope +0.79, mean a_y on g sin(roll) cos(pitch) +0.69
#   (positive: the signs agree; below 1 as |a| at rest is 8.7 m/s^2 and the vehicle moves).
# - Right-handed ZYX angles with the gyro: regressing pitch_dot on [q cos(roll), r sin(roll)]
#   gives [0.53, -0.37], roll_dot on [p, (q sin(roll) + r cos(roll)) tan(pitch)] [0.91, 0.94],
#   yaw_dot on (q sin(roll) + r cos(roll)) / cos(pitch) 1.01: the cross-coupling terms have
#   the signs of the right-handed kinematics (a left-handed or mixed frame flips them).
#   With z up the frame is FLU (x taken as the IMU's x: the vehicle is four-fold symmetric in
#   plan and its "forward" is not documented), the angles ZYX about FLU/ENU: pitch positive
#   nose down, yaw positive counter-clockwise seen from above (the trials turn clockwise,
#   median r -26.7 deg/s). pitch_dot is only about half of q: the pitch angle or the pitch
#   gyro is scaled or filtered in the vehicle's IMU (not corrected here).
# - Depth is positive down and goes with the accelerometer: over the first 0.4 s after the
#   thrust step, while depth starts to grow, the mean a_z is 0.51 +- 0.11 m/s^2 below its rest
#   value (the vehicle accelerates downwards, so the up-axis specific force falls).
#   press is the raw pressure behind depth (9.46 mm of depth per count), kept as a raw channel.
# Assumed, not checked: the IMU sits at the vehicle's reference point, its axes are the body
# axes (no mounting rotation), and the ESC full scale (below).
# Known defect, left in the data for the identification to handle: |a| at rest is 8.70 m/s^2
# (median over the rest rows; 11 % below g: an accelerometer gain or z bias).

description: Haizhe AUV tank trials (Ji 2021, doi:10.17632/7rp2pmr6mx.1)
time: {column: t, unit: s}
# Duty fraction = (pwm - 1100 us) / (1900 us - 1100 us): 0 at the 1100 us idle, full scale at
# 1900 us (a forward-only hobby ESC's 1100-1900 us range; assumed, the dataset does not say).
# The steps to 1180-1238 us are duties 0.10-0.17. Only the idle point matters physically:
# haizhe.yaml's thrust curve is written in this duty, so another full scale only rescales it.
pwm: {idle: 1100, full: 1900}
columns:
  - {source: pwm1, target: cmd_thr1, unit: us}
  - {source: pwm2, target: cmd_thr2, unit: us}
  - {source: pwm3, target: cmd_thr3, unit: us}
  - {source: pwm4, target: cmd_thr4, unit: us}
  - {source: depth, target: depth, unit: m}          # positive down, 0.01 m resolution
  - {source: roll, target: roll, unit: deg}
  - {source: pitch, target: pitch, unit: deg}
  - {source: yaw, target: yaw, unit: deg}            # wrapped into (-pi, pi]
  - {source: w_row, target: p, unit: deg/s}
  - {source: w_pitch, target: q, unit: deg/s}
  - {source: w_yaw, target: r, unit: deg/s}
  - {source: a_x, target: ax, unit: m/s^2}
  - {source: a_y, target: ay, unit: m/s^2}
  - {source: a_z, target: az, unit: m/s^2}
  - {source: voltage, target: voltage, unit: V}
  - {source: press, target: press}                   # raw counts (9.46 mm of depth each)
# Single-sample outliers, reported by the reader (never removed: TrialLog.without_outliers()):
# - depth and press: the depth spikes, one sample 0.07-0.51 m off between neighbours that
#   agree to a few cm. 6 robust sigmas of the depth noise (~0.02 m) finds 13 in 12 of the 146
#   reference trials (1 in the 40 dev trials) and nothing of the dives' motion.
# - r: glitches of the yaw rate at the first row (219.7 deg/s in reference/Normal_49, 1289.1 in
#   dev/PropellerDamage_slight_204: 160 and 1020 sigmas). 50 sigmas: the vehicle's own
#   yaw-rate transients (knocks, with a jump of p at the same sample) reach 20. p and q are not
#   tested: the thrusters' start kicks p by more than 15 sigmas in 73 of the 186 reference and
#   dev trials (motion, not a fault of the gyro), and neither shows a glitch.
outliers:
  channels: {depth: 6, press: 6, r: 50}
