# A short paper-like flight for fast tests and demos: 60 s of alignment with a turn or two,
# then 40 s free inertial.
extends: paper
name: short
description: 100 s random flight (60 s alignment + 40 s free inertial), paper-grade sensors
duration_s: 100.0
align_duration_s: 60.0
trajectory:
  random:
    straight_s: [5.0, 12.0]
    turn_deg: [60.0, 120.0]
    speed_hold_s: [15.0, 40.0]
