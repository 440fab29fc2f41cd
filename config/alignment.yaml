# Parameters of transfer_alignment, in the ROS 2 params-file format: the live nodes read it
# (`--ros-args --params-file`, the launch file) and so does the offline command
# (`transfer-alignment align-bag --params-file`), with the same names.
# Generated from the table in transfer_alignment/align/params.py by
# `python -m transfer_alignment.ros.config config/alignment.yaml`; change values here,
# names and descriptions there.
/**:
  ros__parameters:
    # error filter: Kalman, fixed-xi H-infinity or adaptive compensation H-infinity.
    # One of: kf | hinf | achinf. Fixed after start-up.
    filter: achinf
    # fixed robustness factor xi of the 'hinf' filter.
    # Range (0, 1e+12]. Live: may change while running.
    xi: 1.89
    # seconds of alignment after which the estimates are applied once and the slave navigates
    # free-inertially; 0 aligns continuously.
    # Range [0, 1e+07]. Fixed after start-up.
    align_duration_s: 0.0
    # slave IMU position relative to the master IMU in the master body frame (FLU), m.
    # Range [-1000, 1000] per element. Fixed after start-up.
    lever_arm_m: [0.0, 0.0, 0.0]
    # how much older the master data are than their stamps say, s.
    # Range [0, 10]. Fixed after start-up.
    master_latency_s: 0.0
    # adaptation constant zeta of Eq. 52 (larger: xi larger, closer to Kalman; at 1000 the
    # H-infinity term takes 1 % or less of the information of the widest state direction while
    # the innovations are as expected, and acts when they grow tenfold or more).
    # Range (0, 1e+12]. Live: may change while running.
    zeta: 1000.0
    # gain coefficient sigma of the compensation, Eq. 47.
    # Range (0, 1e+06]. Live: may change while running.
    sigma: 1.0
    # lower bound of the adaptive xi (in the units L gives; a bound above sqrt(lambda_max) of
    # Eq. 51, e.g. 0.5 with L = I on SI states, holds xi where the H-infinity term is
    # negligible).
    # Range (0, 1e+12]. Live: may change while running.
    xi_min: 1.0e-06
    # upper bound of the adaptive xi.
    # Range (0, 1e+12]. Live: may change while running.
    xi_max: 1000.0
    # p in C_P = xi^-p P_z of Eq. 48 (the OCR lost the exponent).
    # Range [0, 10]. Live: may change while running.
    compensation_exponent: 2.0
    # adapt xi (Eqs. 51-52) before the positivity check of Eq. 43 (then the check fails only
    # when a bound clips xi) or check with the previous xi first.
    # One of: adapt_first | check_first. Fixed after start-up.
    adapt_order: adapt_first
    # W of Eq. 52's Delta^T W Delta: innovation (S^-1, the normalised innovation square, chi^2
    # with m degrees of freedom when the filter is consistent), whitened (R^-1) or identity (the
    # literal Delta^T Delta, SI units).
    # One of: innovation | whitened | identity. Fixed after start-up.
    innovation_weight: innovation
    # adaptive filter only: sage_husa estimates the diagonal of R from the innovations (fading
    # memory, gated, floor at the nominal R); none uses the nominal R (the paper's filter).
    # One of: sage_husa | none. Fixed after start-up.
    noise_adaptation: sage_husa
    # fading memory of the noise estimate, s.
    # Range (0, 1e+06]. Fixed after start-up.
    noise_memory_s: 10.0
    # innovations beyond this many standard deviations count as this many in the noise estimate
    # and in Eq. 52 with the innovation weight (outlier gate).
    # Range (0, 1000]. Fixed after start-up.
    noise_gate: 5.0
    # largest noise variance estimate as a multiple of the nominal one.
    # Range [1, 1e+12]. Fixed after start-up.
    noise_ceiling: 10000.0
    # inflate the noise estimate by the innovations' lag-one correlation rho to the
    # white-equivalent variance, (1 + rho) / (1 - rho), rho <= 0.9.
    # Fixed after start-up.
    noise_colour: false
    # L of the H-infinity cost: identity on the SI states (the paper's L = I), navigation
    # (identity on the 12 core states, 0 on the installation states), engineering (L = I on m,
    # m/s, arcmin, mg, deg/h) or initial_std (states normalised by their initial standard
    # deviations; position out of both) or sensor_std (only the sensor and installation states,
    # normalised).
    # One of: identity | navigation | engineering | initial_std | sensor_std. Fixed after
    # start-up.
    hinf_weighting: identity
    # measurement update rate, Hz (at most the slave rate).
    # Range [0.01, 1000]. Live: may change while running.
    update_rate_hz: 10.0
    # attitude residual: Euler angle differences (the paper's Eq. 18) or small-angle DCM (no
    # Euler singularity).
    # One of: euler | dcm. Fixed after start-up.
    attitude_measurement: euler
    # feedback: estimates fed back into the slave navigation and IMU compensation at every
    # update; open_loop: the slave runs uncorrected and the estimates are applied once at the
    # end of alignment.
    # One of: feedback | open_loop. Fixed after start-up.
    correction: feedback
    # standard deviation of the velocity match noise (master error, lever arm, flexure), m/s.
    # Range (0, 100]. Live: may change while running.
    velocity_noise_m_s: 0.05
    # standard deviation of the attitude match noise (master error, flexure, vibration), deg.
    # Range (0, 90]. Live: may change while running.
    attitude_noise_deg: 0.01
    # slave gyro angle random walk for the process noise, deg/sqrt(h).
    # Range (0, 1000]. Live: may change while running.
    gyro_noise_deg_rt_h: 0.005
    # slave accelerometer velocity random walk for the process noise, ug/sqrt(Hz).
    # Range (0, 1e+06]. Live: may change while running.
    accel_noise_ug_rt_hz: 10.0
    # messages: R from the master's odometry (pose orientation, twist linear) and IMU rate
    # covariances plus the installation noise, Q from the slave IMU covariances, each where the
    # messages give them (else the parameters above); parameters: the parameters only.
    # One of: messages | parameters. Live: may change while running.
    noise_source: messages
    # standard deviation of the installation's own velocity match noise, the relative motion of
    # the two IMUs that no state models (a lever arm that flexes, vibration), added to the
    # master's velocity covariance from the messages and not reduced by master_averaging, m/s
    # (0: a rigid lever arm; the mounting and, in full21, the flexure are states).
    # Range [0, 100]. Live: may change while running.
    installation_velocity_noise_m_s: 0.0
    # standard deviation of the installation's own attitude match noise, the relative rotation
    # that no state models (vibration; flexure without flexure states), added to the master's
    # attitude covariance from the messages and not reduced by master_averaging, deg.
    # Range [0, 90]. Live: may change while running.
    installation_attitude_noise_deg: 0.0
    # match the mean of the residuals at every master sample within a filter epoch (the slave
    # navigation read at each master stamp) with the master's covariances from the messages
    # divided by their number: assumes the master's errors white from sample to sample (false
    # for a master whose output errors are correlated; then one master read per epoch).
    # Live: may change while running.
    master_averaging: true
    # initial position error standard deviation, m.
    # Range (0, 1e+06]. Fixed after start-up.
    init_position_std_m: 5.0
    # initial velocity error standard deviation, m/s.
    # Range (0, 1000]. Fixed after start-up.
    init_velocity_std_m_s: 0.1
    # initial east/north misalignment standard deviation, deg.
    # Range (0, 90]. Fixed after start-up.
    init_level_std_deg: 0.5
    # initial up (yaw) misalignment standard deviation, deg.
    # Range (0, 180]. Fixed after start-up.
    init_yaw_std_deg: 1.0
    # initial accelerometer bias standard deviation, mg.
    # Range (0, 1000]. Fixed after start-up.
    init_accel_bias_std_mg: 0.2
    # initial gyro drift standard deviation, deg/h.
    # Range (0, 100000]. Fixed after start-up.
    init_gyro_bias_std_deg_h: 2.0
    # deliberate error of the slave's initial attitude (misalignment phi, ENU, deg) for
    # convergence tests and the paper's experiment; 0 in operation.
    # Range [-180, 180] per element. Fixed after start-up.
    init_attitude_error_deg: [0.0, 0.0, 0.0]
    # known nominal rotation of the slave body relative to the master body (roll, pitch, yaw
    # about the master FLU axes, deg).
    # Range [-180, 180] per element. Fixed after start-up.
    mounting_rpy_deg: [0.0, 0.0, 0.0]
    # what a slave/imu sample means: instantaneous (the value at the stamp, REP-145 drivers) or
    # mean (the average over the interval ending at the stamp, increments / interval).
    # One of: instantaneous | mean. Fixed after start-up.
    slave_imu_sampling: instantaneous
    # what a master/imu sample means (the rate of the lever-arm term): instantaneous or mean, as
    # slave_imu_sampling.
    # One of: instantaneous | mean. Fixed after start-up.
    master_imu_sampling: instantaneous
    # error model: the paper's 12 states (paper12); mount15 adds 3 mounting-misalignment angles
    # (slave body axes); flex21 adds those and a wing-flexure angle and rate per axis
    # (second-order Markov); full15: attitude, 3-axis velocity (vertical velocity matched), gyro
    # drift, 3-axis accelerometer bias and mounting, no position states (the position follows
    # the master while aligning); full21: full15 plus the flexure of flex21; auto (the default):
    # a bank of the bank_models candidates side by side, weighted by their innovation likelihood
    # (align/bank.py); every default candidate carries the mounting states, because a real
    # mounting is known to about a degree only.
    # One of: paper12 | mount15 | flex21 | full15 | full21 | auto. Fixed after start-up.
    model: auto
    # model auto: the candidate models, comma-separated (at least two of paper12, mount15,
    # flex21, full15, full21).
    # Fixed after start-up.
    bank_models: full15,full21
    # add a state for the master's time delay beyond master_latency_s, estimated online (1
    # state).
    # Fixed after start-up.
    estimate_delay: false
    # add states for the error of lever_arm_m, for a roughly known lever arm (3 states).
    # Fixed after start-up.
    estimate_lever_arm: false
    # initial mounting-misalignment standard deviation per axis (mount15, flex21, full15,
    # full21), deg.
    # Range (0, 30]. Fixed after start-up.
    init_mounting_std_deg: 1.0
    # flexure angle standard deviation per slave body axis (FLU x, y, z; flex21, full21), deg.
    # Range (0, 10] per element. Live: may change while running.
    flexure_sigma_deg: [0.1, 0.05, 0.02]
    # flexure bandwidth beta per slave body axis (FLU x, y, z; flex21, full21): theta'' + 2 beta
    # theta' + beta^2 theta = w, rad/s.
    # Range (0, 100] per element. Live: may change while running.
    flexure_beta_rad_s: [1.0, 1.0, 1.0]
    # initial standard deviation of the master delay beyond master_latency_s (estimate_delay),
    # ms.
    # Range (0, 10000]. Fixed after start-up.
    init_delay_std_ms: 50.0
    # random walk of the master delay (estimate_delay), ms/sqrt(s); 0: a constant.
    # Range [0, 1000]. Live: may change while running.
    delay_random_walk_ms_rt_s: 0.1
    # initial standard deviation of the lever-arm error per axis (estimate_lever_arm), m.
    # Range (0, 100]. Fixed after start-up.
    init_lever_arm_std_m: 1.0
    # master data older than this (slave stamp minus latest master stamp) make the filter coast:
    # state DEGRADED.
    # Range (0, 60]. Live: may change while running.
    master_timeout_s: 0.5
    # slave IMU gaps up to this are bridged by one longer step; longer gaps restart the
    # alignment from the master.
    # Range (0, 60]. Live: may change while running.
    max_slave_gap_s: 0.1
    # a stamp more than this before its stream's latest is a backwards time jump (looping bag,
    # restarted /clock): once confirmed the alignment restarts cleanly; nearer ones are rejected
    # as out of order, s.
    # Range [0, 1e+09]. Live: may change while running.
    max_time_jump_back_s: 1.0
    # treat any backwards stamp as a time jump, not only those beyond max_time_jump_back_s (as
    # robot_localization's reset_on_time_jump).
    # Live: may change while running.
    reset_on_time_jump: false
    # a time jump (back beyond max_time_jump_back_s, or ahead beyond the stream's gap limit
    # max_slave_gap_s / master_timeout_s) is confirmed once consecutive samples beyond it, in
    # order among themselves, span this; they are rejected until then, so a single bad stamp is
    # only rejected (0: the first sample confirms), s.
    # Range [0, 60]. Live: may change while running.
    time_jump_confirm_s: 0.01
    # known fixed offset of the master clock: master stamp minus slave stamp of the same
    # instant, subtracted from the master stamps, s.
    # Range [-1e+06, 1e+06]. Fixed after start-up.
    master_clock_offset_s: 0.0
    # a master sample stamped further than this from the latest slave stamp when it arrives
    # means a clock offset (or data that late): the master is not used (WAITING / DEGRADED with
    # the reason) until they agree, s.
    # Range (0, 1e+06]. Live: may change while running.
    max_clock_offset_s: 1.0
    # IMU samples (slave and master) with a larger angular rate magnitude are rejected as
    # implausible, rad/s.
    # Range (0, 10000]. Live: may change while running.
    max_gyro_rate_rad_s: 35.0
    # IMU samples (slave and master) with a larger specific force magnitude are rejected as
    # implausible, m/s^2.
    # Range (0, 100000]. Live: may change while running.
    max_specific_force_m_s2: 500.0
    # master samples with a larger speed are rejected as implausible, m/s.
    # Range (0, 100000]. Live: may change while running.
    max_master_speed_m_s: 1000.0
    # master samples with a larger height magnitude (above or below the WGS-84 ellipsoid) are
    # rejected as implausible, m.
    # Range (0, 1e+07]. Live: may change while running.
    max_master_height_m: 100000.0
    # window of the gravity-direction check: a mean specific force pointing down in ENU (gravity
    # on -z: NED/FRD data labelled ENU/FLU) refuses the master (from master/imu) or fails the
    # alignment (slave); 0 disables, s.
    # Range [0, 60]. Live: may change while running.
    frame_check_window_s: 1.0
    # mean normalised innovation squared per measurement over divergence_window_s above which
    # the filter has diverged: FAILED, restart from the master (about 1 for a consistent Kalman
    # filter); 0 disables.
    # Range [0, 1e+12]. Live: may change while running.
    divergence_nis: 1000.0
    # window of the divergence test, s.
    # Range (0, 3600]. Live: may change while running.
    divergence_window_s: 10.0
    # condition (33)/(43) failing (compensation or fallback) on every update for this long means
    # the H-infinity filter has failed: FAILED, restart from the master; 0 disables, s.
    # Range [0, 1e+06]. Live: may change while running.
    max_positivity_failure_s: 20.0
    # largest asymmetry of P (max abs(P - P^T)) relative to its largest variance before the
    # filter has failed: FAILED, restart from the master.
    # Range (0, 1]. Live: may change while running.
    max_covariance_asymmetry: 1.0e-06
    # ALIGNED needs the east and north misalignment standard deviations below this, arcmin.
    # Range (0, 10000]. Live: may change while running.
    aligned_level_std_arcmin: 0.5
    # ALIGNED needs the up misalignment standard deviation below this, arcmin.
    # Range (0, 10000]. Live: may change while running.
    aligned_yaw_std_arcmin: 3.0
    # ALIGNED needs every gyro drift standard deviation below this, deg/h.
    # Range (0, 100000]. Live: may change while running.
    aligned_gyro_std_deg_h: 0.15
    # the criteria must hold this long before ALIGNED, s.
    # Range [0, 10000]. Live: may change while running.
    aligned_hold_s: 5.0
    # local ENU world frame: frame of slave/odometry; with frame_id_check strict, the expected
    # header.frame_id of master/odometry (empty accepts any).
    # Fixed after start-up.
    world_frame: enu
    # master body frame: with frame_id_check strict, the expected child_frame_id of
    # master/odometry and frame_id of master/fix and master/imu (empty accepts any).
    # Fixed after start-up.
    master_frame: master_body
    # slave IMU body frame: frame of the bias estimates, slave/odometry child and slave/fix;
    # with frame_id_check strict, the expected frame_id of slave/imu (empty accepts any).
    # Fixed after start-up.
    slave_frame: slave_imu

/**/alignment:
  ros__parameters:
    # input frame ids: 'first_seen' accepts the ids each input topic first carries and refuses a
    # later change (until alignment/reset); 'strict' requires world_frame / master_frame /
    # slave_frame.
    # One of: first_seen | strict. Fixed after start-up.
    frame_id_check: first_seen
    # master/odometry is NED world and FRD body, master/imu FRD (converted to ENU / FLU on
    # intake).
    # Fixed after start-up.
    master_ned: false
    # slave/imu is in FRD axes (converted to FLU on intake).
    # Fixed after start-up.
    slave_frd: false
    # period of the /diagnostics array, s (node clock).
    # Range [0.01, 3600]. Fixed after start-up.
    diagnostics_period_s: 1.0
    # keep-last depth of each input subscription: messages a busy node can fall behind before
    # the oldest are dropped (raise it for recordings played faster than real time).
    # Range [1, 100000]. Fixed after start-up.
    input_queue_depth: 200
    # /diagnostics reports WAITING / STALE when no alignment output came for this long, s (node
    # clock); 0 never.
    # Range [0, 3600]. Fixed after start-up.
    stale_after_s: 3.0
    # filters to run side by side with the main one on the same input stream, comma-separated
    # (e.g. 'kf,hinf'): each publishes its estimates under alignment/<filter>/ (misalignment,
    # gyro_bias, accel_bias, xi) and costs as much CPU as the main one; the contract's outputs
    # stay the main filter's.
    # Fixed after start-up.
    shadow_filters: ''
    # executor that runs the node: rclpy.experimental's EventsExecutor or the
    # SingleThreadedExecutor.
    # One of: events | single_threaded. Fixed after start-up.
    executor: events

/**/master_bridge:
  ros__parameters:
    # where the messages come from.
    # One of: sim | topic. Fixed after start-up.
    source: sim
    # sim source: scenario name (config/scenarios) or YAML path; both bridges must use the same.
    # Fixed after start-up.
    scenario: short
    # sim source: random seed of the flight, -1 for the scenario's.
    # Range [-1, 2.14748e+09]. Fixed after start-up.
    seed: -1
    # sim source: group number of the flight (paper_groups).
    # Range [0, 1e+06]. Fixed after start-up.
    group: 0
    # sim source: simulated seconds per wall-clock second when pacing or publishing the clock.
    # Range (0, 1000]. Fixed after start-up.
    rate: 1.0
    # sim source: drive /clock from this bridge (the master's default).
    # Fixed after start-up.
    publish_clock: true
    # sim source: publish each sample when /clock reaches its stamp (the slave's default).
    # Fixed after start-up.
    follow_clock: false
    # sim source: stamp of the flight's t = 0, s (the same in both bridges); later than the wall
    # clock at start-up, it schedules the start at that wall time.
    # Range (0, 1e+10]. Fixed after start-up.
    start_time_s: 1000.0
    # sim source: wall seconds between the subscribers being there and the start of the flight.
    # Range [0, 3600]. Fixed after start-up.
    start_delay_s: 1.0
    # sim source: samples are held until every data topic has this many subscribers.
    # Range [0, 1000]. Fixed after start-up.
    wait_for_subscribers: 1
    # sim source, publish_clock: the flight starts when /clock has this many subscribers.
    # Range [0, 1000]. Fixed after start-up.
    clock_subscribers: 1
    # sim source: wall-clock rate of the pacing timer and of /clock, Hz.
    # Range [1, 10000]. Fixed after start-up.
    tick_hz: 200.0
    # topic source: the driver's Odometry is NED world / FRD body and its Imu FRD.
    # Fixed after start-up.
    ned: false
    # topic source: added to every driver stamp, s.
    # Range [-1e+06, 1e+06]. Fixed after start-up.
    time_offset_s: 0.0
    # topic source: angular velocity standard deviation for Imu messages without covariance,
    # rad/s (0: leave unknown).
    # Range [0, 100]. Fixed after start-up.
    gyro_std_rad_s: 0.0
    # topic source: specific force standard deviation for Imu messages without covariance, m/s^2
    # (0: leave unknown).
    # Range [0, 1000]. Fixed after start-up.
    accel_std_m_s2: 0.0
    # topic source: position standard deviation for messages without covariance, m (0: leave
    # unknown).
    # Range [0, 1e+06]. Fixed after start-up.
    position_std_m: 0.0
    # topic source: velocity standard deviation for Odometry without twist covariance, m/s (0:
    # leave unknown).
    # Range [0, 1000]. Fixed after start-up.
    velocity_std_m_s: 0.0
    # topic source: attitude standard deviation for Odometry without pose covariance, deg (0:
    # leave unknown).
    # Range [0, 180]. Fixed after start-up.
    attitude_std_deg: 0.0
    # executor that runs the node: rclpy.experimental's EventsExecutor or the
    # SingleThreadedExecutor.
    # One of: events | single_threaded. Fixed after start-up.
    executor: events

/**/slave_imu:
  ros__parameters:
    # where the messages come from.
    # One of: sim | topic. Fixed after start-up.
    source: sim
    # sim source: scenario name (config/scenarios) or YAML path; both bridges must use the same.
    # Fixed after start-up.
    scenario: short
    # sim source: random seed of the flight, -1 for the scenario's.
    # Range [-1, 2.14748e+09]. Fixed after start-up.
    seed: -1
    # sim source: group number of the flight (paper_groups).
    # Range [0, 1e+06]. Fixed after start-up.
    group: 0
    # sim source: simulated seconds per wall-clock second when pacing or publishing the clock.
    # Range (0, 1000]. Fixed after start-up.
    rate: 1.0
    # sim source: drive /clock from this bridge (the master's default).
    # Fixed after start-up.
    publish_clock: false
    # sim source: publish each sample when /clock reaches its stamp (the slave's default).
    # Fixed after start-up.
    follow_clock: true
    # sim source: stamp of the flight's t = 0, s (the same in both bridges); later than the wall
    # clock at start-up, it schedules the start at that wall time.
    # Range (0, 1e+10]. Fixed after start-up.
    start_time_s: 1000.0
    # sim source: wall seconds between the subscribers being there and the start of the flight.
    # Range [0, 3600]. Fixed after start-up.
    start_delay_s: 1.0
    # sim source: samples are held until every data topic has this many subscribers.
    # Range [0, 1000]. Fixed after start-up.
    wait_for_subscribers: 1
    # sim source, publish_clock: the flight starts when /clock has this many subscribers.
    # Range [0, 1000]. Fixed after start-up.
    clock_subscribers: 1
    # sim source: wall-clock rate of the pacing timer and of /clock, Hz.
    # Range [1, 10000]. Fixed after start-up.
    tick_hz: 200.0
    # topic source: the driver's Imu is in FRD axes.
    # Fixed after start-up.
    frd: false
    # topic source: nominal rotation of the sensor axes in the slave body (roll, pitch, yaw
    # about the body FLU axes, applied Z-Y-X, deg): v_body = R v_sensor.
    # Range [-180, 180] per element. Fixed after start-up.
    sensor_rpy_deg: [0.0, 0.0, 0.0]
    # topic source: added to every driver stamp, s.
    # Range [-1e+06, 1e+06]. Fixed after start-up.
    time_offset_s: 0.0
    # topic source: angular velocity standard deviation for Imu messages without covariance,
    # rad/s (0: leave unknown).
    # Range [0, 100]. Fixed after start-up.
    gyro_std_rad_s: 0.0
    # topic source: specific force standard deviation for Imu messages without covariance, m/s^2
    # (0: leave unknown).
    # Range [0, 1000]. Fixed after start-up.
    accel_std_m_s2: 0.0
    # executor that runs the node: rclpy.experimental's EventsExecutor or the
    # SingleThreadedExecutor.
    # One of: events | single_threaded. Fixed after start-up.
    executor: events
