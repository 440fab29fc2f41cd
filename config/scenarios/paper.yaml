# The paper's experiment (MODEL.md, "The paper's experiment"): a Y-7 near 32 N, 119 E, master
# and slave SINS at 200 Hz, 234 s of transfer alignment while manoeuvring, then 600 s of pure
# inertial navigation of the slave. Nominal environment: only the constant errors and white
# noise of the filter's own model (paper_complex.yaml adds the unmodelled effects).
# Axes: body FLU (x forward, y left, z up), nav ENU; angles in degrees where the name says so.
name: paper
description: Paper-grade sensors, random manoeuvring flight, 234 s alignment + 600 s free inertial
seed: 20200707                 # group g of paper_groups() seeds from (seed, g)
duration_s: 834.0              # whole flight, s
align_duration_s: 234.0        # alignment part (the rest is free inertial), s
master_nav: strapdown          # strapdown: the project's strapdown on the master IMU;
                               # truth: the exact master state
master_start: levelled         # levelled: the master starts with the tilt a levelling alignment
                               # leaves (accelerometer bias / g, so no Schuler swing), exact
                               # heading; perfect: exact attitude (a 0.05 mg bias then swings
                               # the master velocity by about 0.4 m/s)

rates:
  slave_imu_hz: 200.0
  master_imu_hz: 200.0         # the master strapdown's own rate
  master_nav_hz: 50.0          # published master solution and IMU (must divide master_imu_hz)
  stamp_jitter_s: 0.0          # std of Gaussian stamp jitter (clipped to a quarter interval), s

place:
  lat_deg: 32.0
  lon_deg: 119.0
  height_m: 3000.0             # constant flight height above the ellipsoid (V_U = 0), m

trajectory:
  kind: random                 # random (seeded, below) or segments (listed)
  initial_yaw_deg: null        # yaw at t = 0, counter-clockwise from north; null: random
  random:                      # [lo, hi] ranges drawn uniformly (a single number: fixed)
    speed_m_s: [40.0, 70.0]    # airspeed = ground speed (no wind), velocity along the heading
    bank_deg: [20.0, 30.0]     # coordinated turns: heading rate = g tan(bank) / V
    straight_s: [10.0, 40.0]   # wings-level legs between turns
    turn_deg: [45.0, 180.0]    # heading change of a single turn
    s_turn_probability: 0.4    # chance that a manoeuvre is an S-turn (alternating banks)
    s_turn_legs: [2, 4]
    s_turn_leg_deg: [20.0, 60.0]
    transition_s: [4.0, 8.0]   # roll-in / roll-out / reversal (C2 smoothstep), s
    speed_hold_s: [20.0, 100.0]
    speed_accel_m_s2: 0.5      # peak longitudinal acceleration of a speed change
  segments: []                 # kind: segments: [{duration_s, speed_m_s, bank_deg, transition_s}]
  pitch:                       # attitude (angle-of-attack) oscillation; the flight path stays level
    trim_deg: [1.0, 3.0]
    swing_deg: [1.0, 4.0]      # total peak of the swing components
    swing_period_s: [8.0, 40.0]
    components: 3

mounting_rpy_deg: [0.1, -0.2, 0.5]  # true slave-to-master mounting: roll, pitch, yaw about the
                                    # master FLU axes, applied Z-Y-X (the aligner's convention)
lever_arm_m: [1.5, -6.0, 0.3]       # slave IMU relative to the master IMU, master body FLU, m

imu:
  master:
    sampling: random_sign      # constants and scale factors: random_sign (magnitudes as given,
                               # random sign per axis), fixed (as given), gaussian (given = 1 sigma)
    gyro_bias_deg_h: 0.02      # constant drift, per axis (a number or [x, y, z])
    accel_bias_mg: 0.05        # constant bias
    gyro_arw_deg_sqrt_h: 0.002 # angle random walk (white rate noise density)
    accel_vrw_ug_sqrt_hz: 5.0  # velocity random walk (white specific-force noise density)
  slave:
    sampling: random_sign
    gyro_bias_deg_h: 1.2
    accel_bias_mg: 0.1
    gyro_arw_deg_sqrt_h: 0.005 # white noise; a drift estimate over T s cannot beat ARW/sqrt(T):
    accel_vrw_ug_sqrt_hz: 10.0 # 0.05 deg/sqrt(h) would floor it at 0.2 deg/h after 234 s

complex:                       # the unmodelled effects of a complex dynamic environment
  enabled: false
  master:
    gyro_markov_sigma_deg_h: 0.005  # first-order Markov drift, stationary std
    gyro_markov_tau_s: 300.0        # its correlation time
    gyro_scale_ppm: 5.0
    accel_scale_ppm: 5.0
  slave:
    gyro_markov_sigma_deg_h: 0.3
    gyro_markov_tau_s: 100.0
    gyro_scale_ppm: 50.0
    accel_scale_ppm: 100.0
  vibration:                   # bursts of angular vibration of the slave (true motion)
    rate_per_s: 0.05           # Poisson rate of burst starts
    amplitude_deg: [0.01, 0.05]
    frequency_hz: [5.0, 20.0]  # below a quarter of the slave rate
    duration_s: [2.0, 6.0]     # Hann-windowed bursts
  flexure:                     # wing flexure: second-order Markov angle per FLU axis,
    sigma_deg: [0.1, 0.05, 0.02]  # theta'' + 2 beta theta' + beta^2 theta = w, std sigma
    beta_rad_s: [1.0, 1.0, 1.0]
  master_latency_s: 0.01       # master data stamped this much after their time of validity
