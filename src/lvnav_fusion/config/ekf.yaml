# Every parameter of lvnav_fusion's ekf_node, with its default: the node run with this
# file behaves as the node run without it. Load it with
#   ros2 run lvnav_fusion ekf_node --ros-args --params-file <this file>
# (installed as share/lvnav_fusion/config/ekf.yaml), copy it and edit what your robot
# needs. Laid out like robot_localization's params/ekf.yaml: a comment above every key.
# Dotted configuration keys (fusion.gps.topic, ...) are nested maps here; the same keys
# are lvnav's configuration (src/lvnav_sim/lvnav_sim/config/schema.yaml: symbol, unit,
# range, doc) and work as -p key:=value too. Docs: docs/fusion.md.
ekf_node:
  ros__parameters:
    # ==== Configuration source ====
    # A named preset (lvnav_sim's config/presets/: sa-on, sa-off, dgps, ...), and/or a
    # configuration file (YAML, the schema's keys), read first; every key below overrides
    # it, so delete from this file the keys the preset or file should set. Empty: the
    # schema's defaults.
    preset: ''
    # A configuration file (path), read after the preset.
    config_file: ''

    # ==== The node ====
    # QoS reliability of the input subscriptions: reliable or best_effort (match a sensor
    # driver that publishes best effort; a reliable subscription does not hear it).
    input_reliability: reliable
    # Inputs are merged in stamp order before the filter; a kind silent this long (sim
    # seconds; a GPS outage) stops holding the others back. Range [0.01, 3600] s.
    input_merge_max_wait_s: 2.0
    # The waiting inputs are applied after this long (wall seconds) without any input.
    # Range [0.01, 60] s.
    input_flush_idle_s: 0.5
    # Follow /clock (a bag played with --clock, sim_node) instead of the system clock. The
    # filter uses header stamps only; the clock serves the future-stamp check and the 1 Hz
    # /diagnostics timer.
    use_sim_time: false

    # ==== Outputs: REP-105 TF and the fused fix (robot_localization's names) ====
    # Publish /tf (tf2_msgs/TFMessage) at every estimate: odom_frame -> base_link_frame
    # (dead reckoning from the filter's speed and yaw rate: continuous, never jumps) and
    # map_frame -> odom_frame (takes the corrections of fixes, headings and map-matched
    # poses; not sent before the filter has an absolute position). false: no /tf at all
    # (another node publishes the TF tree).
    publish_tf: true
    # The frame of the filter's position: ENU at the datum (fusion.datum, datum.*).
    map_frame: map
    # The dead-reckoning frame; starts at its origin with the filter's first heading.
    odom_frame: odom
    # The vehicle frame (REP-105 base_link), child of odom_frame; also the frame_id of
    # /lvnav/fusion/fix.
    base_link_frame: base_link
    # The frame of /lvnav/fusion/odometry's pose: map_frame (the fused pose, default) or
    # odom_frame (the continuous dead-reckoned pose, as robot_localization's odom
    # instance). Any other value: one line, exit 2.
    world_frame: map
    # Publish /lvnav/fusion/fix (sensor_msgs/NavSatFix, as navsat_transform's
    # gps/filtered): the fused position in WGS-84 at the datum with its covariance (ENU,
    # up not estimated: 1e6 m^2), after every input but the gyro's.
    publish_filtered_gps: true

    # ==== Per-input options ====
    # One topic may feed several inputs (an Imu: fusion.gyro.source imu for its
    # angular_velocity and compass.enabled for its orientation, both topics the same).
    # The covariance source of each input is fusion.speed.covariance,
    # fusion.gps.covariance, fusion.heading.covariance (model: the filter's own; message).
    # The message of the compass input: imu (sensor_msgs/Imu orientation) or odometry
    # (the pose orientation of a nav_msgs/Odometry, e.g. the wheel odometry's yaw).
    fusion.compass.source: imu
    # The message of the GPS heading input: imu or odometry.
    fusion.gps_heading.source: imu
    # Latency of the yaw-rate input, s: a record stamped t describes the vehicle at
    # t - delay_s; the filter applies it there and replays what came after.
    fusion.gyro.delay_s: 0.0
    # Latency of the odometer / wheel-speed input, s.
    fusion.odometer.delay_s: 0.0
    # Latency of the fixes, s (a logger stamping positions ~0.5 s late: 0.5).
    fusion.gps.delay_s: 0.0
    # Latency of the compass (Imu orientation) input, s.
    fusion.compass.delay_s: 0.0
    # Latency of the GPS heading input, s.
    fusion.gps_heading.delay_s: 0.0
    # Latency of the map-matched pose input, s.
    fusion.mapmatch.delay_s: 0.0
    # How late a map-matched pose may arrive, s behind the filter's newest stamp, and
    # still be fused at its stamp (rewind and replay, robot_localization's
    # smooth_lagged_data + history_length); 0: filter.reorder_window_s. The pose is
    # computed from the filter's own output, so it always comes late (docs/demo.md):
    # 5 s covers mapmatch_node's lag in make demo at 6x real time (p99 0.13-0.64 s, max
    # 2.1 s) with a margin; at 10x it reached 15 s (make demo's preset sets 15).
    fusion.mapmatch.max_lag_s: 5.0
    # Read the sensors' mounts from /tf_static (tf2_msgs/TFMessage, transient local, as
    # tf2's static broadcaster publishes): an Imu input whose message's header.frame_id
    # is below base_link_frame in the static tree (a chain of transforms is composed)
    # uses that rotation, which wins over the mount_*_deg parameters below (logged once
    # per input); the parameters stay the fallback (no /tf_static, another frame). A bad
    # static transform (NaN, a quaternion not of unit norm) is refused and counted under
    # tf_static on /diagnostics. false: the parameters only.
    use_tf_static: true
    # Mount of the yaw-rate Imu relative to base_link_frame, degrees, as
    # static_transform_publisher's yaw pitch roll (R = Rz(yaw) Ry(pitch) Rx(roll)). A
    # Clearpath Husky's IMU: roll 90, yaw -90. fusion.gyro.imu_axis then picks the
    # base_link axis (z).
    fusion.gyro.mount_roll_deg: 0.0
    # Mount pitch of the yaw-rate Imu, degrees.
    fusion.gyro.mount_pitch_deg: 0.0
    # Mount yaw of the yaw-rate Imu, degrees.
    fusion.gyro.mount_yaw_deg: 0.0
    # Mount of the compass Imu (its orientation gives base_link's heading), degrees; the
    # same values as the gyro's when one IMU feeds both.
    fusion.compass.mount_roll_deg: 0.0
    # Mount pitch of the compass Imu, degrees.
    fusion.compass.mount_pitch_deg: 0.0
    # Mount yaw of the compass Imu, degrees.
    fusion.compass.mount_yaw_deg: 0.0
    # Mount of the GPS heading Imu, degrees.
    fusion.gps_heading.mount_roll_deg: 0.0
    # Mount pitch of the GPS heading Imu, degrees.
    fusion.gps_heading.mount_pitch_deg: 0.0
    # Mount yaw of the GPS heading Imu, degrees.
    fusion.gps_heading.mount_yaw_deg: 0.0

    # ==== Without fixes, and after a lock-out ====
    # With no fix or map pose accepted for this long (s), or none yet, the odometer
    # scale-factor bias is a consider state: wheel speed alone does not observe it, so
    # speed and odometer updates leave it at its prior. 0: never.
    fusion.aiding_timeout_s: 10.0
    # Fixes rejected by the innovation test for this long (s) reset the position to the
    # fix (PX4-style), counted as reset on /diagnostics. 0: never.
    fusion.gps.reset_after_s: 7.0

    # ==== Inputs: which sensors the filter fuses (per input: enabled, then fusion.<input>.*) ====
    # a rate gyro is present.
    gyro.enabled: true
    # heading-rate input: raw gyro volts (geometry_msgs/Vector3Stamped, Eq. 3.3),
    # sensor_msgs/Imu angular_velocity (about fusion.gyro.imu_axis, CCW+, REP-103) or a
    # nav_msgs/Odometry twist.twist.angular.z (a wheel odometry's yaw rate, CCW+; robots
    # without an IMU); gyro.enabled false: none. one of volts, imu, odometry.
    fusion.gyro.source: volts
    # noise of the heading-rate input: model (filter.gyro_noise_rms_rad_s) or message (the
    # Imu angular_velocity_covariance of the axis, the Odometry twist covariance [5][5],
    # when positive), taken as the spectral density variance x the interval since the
    # previous sample. one of model, message.
    fusion.gyro.covariance: model
    # topic of the heading-rate input.
    fusion.gyro.topic: /lvnav/gyro/volts
    # the Imu angular_velocity component that points up (z for REP-103 base_link; a rotated
    # IMU: the axis its accelerometer sees +g on). one of z, y, x, -z, -y, -x.
    fusion.gyro.imu_axis: z
    # an odometer is present.
    odometer.enabled: true
    # distance input: cumulative pulse count (sensor_msgs/JointState) or nav_msgs/Odometry
    # twist.linear.x (speed); odometer.enabled false: none. one of pulses, twist.
    fusion.odometer.source: pulses
    # topic of the distance/speed input.
    fusion.odometer.topic: /lvnav/odometer/pulses
    # R of a twist speed: filter.speed_noise_rms_m_s or the message twist covariance (when
    # positive). one of model, message.
    fusion.speed.covariance: message
    # GPS position fixes are present.
    gps.enabled: true
    # sensor_msgs/NavSatFix position fixes (gps.enabled).
    fusion.gps.topic: /lvnav/gps/fix
    # R of a fix: the filter model (filter.gps_noise_rms_m, bias states carry the rest) or the
    # message position_covariance (when its type is not UNKNOWN). one of model, message.
    fusion.gps.covariance: model
    # a fluxgate compass is present.
    compass.enabled: false
    # sensor_msgs/Imu orientation = compass yaw (compass.enabled).
    fusion.compass.topic: /lvnav/compass/heading
    # a two-antenna GPS heading is present.
    gps_heading.enabled: false
    # sensor_msgs/Imu orientation = GPS-based yaw (gps_heading.enabled).
    fusion.gps_heading.topic: /lvnav/gps/heading
    # R of a heading: the filter model or the message orientation_covariance yaw entry. one of
    # model, message.
    fusion.heading.covariance: model
    # a cross-track position measurement from map-matching is fused.
    map_matching.enabled: false
    # geometry_msgs/PoseWithCovarianceStamped map-matched position (map_matching.enabled); its
    # covariance is used.
    fusion.mapmatch.topic: /lvnav/mapmatch/pose

    # ==== The map frame: ENU at the datum ====
    # ENU origin of the map frame: datum.* or the first valid fix (fusing a bag from
    # elsewhere). one of config, first_fix.
    fusion.datum: config
    # geodetic latitude of the ENU origin (map frame). unit deg. range [-89.0, 89.0].
    datum.latitude_deg: 37.4275
    # longitude of the ENU origin. unit deg. range [-180.0, 180.0].
    datum.longitude_deg: -122.1697
    # ellipsoidal height of the ENU origin. unit m. range [-500.0, 9000.0].
    datum.altitude_m: 30.0

    # ==== Sensor nominal values the filter uses (and the rates of the too_fast check) ====
    # output sample rate of the simulated gyro. unit Hz. range [0.1, 1000.0].
    gyro.rate_hz: 10.0
    # output at zero rate. unit V. range [0.0, 10.0]. symbol V_nominal. thesis Section 3.2.4.
    gyro.nominal_voltage_v: 2.5
    # true scale factor. unit rad/s/V. range [0.01, 10.0]. symbol K_T. thesis Table A.5.
    gyro.true_scale_factor_rad_s_per_v: 0.7854
    # fractional error of the nominal scale factor used to convert volts (K_nominal = K_T (1 +
    # dK/K_T)); the thesis uses 0.01 and 0.05. range [-0.5, 0.5]. symbol dK/K_T. thesis Eq.
    # 3.5.
    gyro.scale_factor_error_fraction: 0.0
    # white noise RMS of one sample per filter period T (0.6 mV x K_T, Section 3.2.2); faster
    # samples get RMS x sqrt(T / dt). unit rad/s. range [0.0, 1.0]. symbol v_omega. thesis
    # Table A.6.
    gyro.noise_rms_rad_s: 0.000471
    # rate at which the cumulative pulse count is published. unit Hz. range [0.1, 1000.0].
    odometer.rate_hz: 10.0
    # nominal distance per pulse (0.01 to 0.20 in the thesis). unit m. range [0.001, 2.0].
    # symbol S_o. thesis Section 6.6.
    odometer.nominal_scale_factor_m_per_pulse: 0.2
    # speed-dependent scale-factor bias, m/(pulse m/s) (= s with pulse a count): Delta S = S_b
    # + K_S_b V. unit s. range [-0.01, 0.01]. symbol K_S_b. thesis Table A.5.
    odometer.speed_error_rate: 9.0e-05
    # stand-alone with SA on / SA off (second-order Gauss-Markov per axis), or DGPS (two
    # first-order Gauss-Markov per axis). one of sa_on, sa_off, dgps. thesis Section 3.5.
    gps.mode: sa_on
    # fix rate (one per filter period by default). unit Hz. range [0.01, 100.0].
    gps.rate_hz: 2.0
    # white noise per axis per fix. unit m. range [0.0, 100.0]. symbol v_px,r, v_py,r. thesis
    # Table A.6.
    gps.noise_rms_m: 1.4
    # compass.rate_hz. unit Hz. range [0.01, 100.0].
    compass.rate_hz: 2.0
    # compass.noise_rms_rad. unit rad. range [0.0, 3.0]. symbol v_Theta. thesis Table A.6.
    compass.noise_rms_rad: 0.0349
    # gps_heading.rate_hz. unit Hz. range [0.01, 100.0].
    gps_heading.rate_hz: 2.0
    # gps_heading.noise_rms_rad. unit rad. range [0.0, 3.0]. symbol v_Theta. thesis Table A.6.
    gps_heading.noise_rms_rad: 0.0349
    # heading needs one satellite. thesis Section 3.5.4.
    gps_heading.available_during_outage: true
    # map_matching.reference_noise_rms_m. unit m. range [0.0, 100.0]. symbol v_m. thesis Table
    # A.6.
    map_matching.reference_noise_rms_m: 0.0

    # ==== Record handling: stamps, bursts, restarts ====
    # Kalman filter update period. unit s. range [0.01, 10.0]. symbol T. thesis Section 6.1.
    run.filter_period_s: 0.5
    # a fix, heading or twist speed is rejected as too_fast when its input already has this
    # many records (accepted or not) within one sensor period (1 / gps.rate_hz,
    # compass.rate_hz, gps_heading.rate_hz, odometer.rate_hz) of it: a burst (each update
    # counts as independent information); a stream up to about twice its configured rate
    # passes; 0 disables. range [0, 1000].
    fusion.max_records_per_period: 2
    # records more than fusion.reset_jump_s behind the newest stamp are stale; the filter
    # resets (the source restarted, a bag looping) only when such records span this much of
    # their own time while no newer record arrives. unit s. range [0.0, 10000.0].
    fusion.restart_confirm_s: 1.0
    # a record this much older than the newest stamp may mean the source restarted (a bag
    # looping): the filter resets if fusion.restart_confirm_s confirms it, else the record is
    # stale. unit s. range [0.0, 1000000.0].
    fusion.reset_jump_s: 3.0
    # records stamped more than this ahead of the receiver clock are rejected (future). unit
    # s. range [0.0, 1000000.0].
    fusion.max_future_s: 0.5
    # without a heading sensor the filter starts from the course between two fixes this far
    # apart. unit m. range [0.1, 10000.0].
    fusion.init_distance_m: 10.0
    # offline fusion writes an estimate this often (filter time); 0: after every input. unit
    # s. range [0.0, 60.0].
    fusion.output_period_s: 0.1

    # ==== The filter model (thesis Chapter 5, Tables A.1-A.3) ====
    # printed (m/s^2)^2/s. unit m**2/s**5. range [0.0, 1000.0]. symbol u_a. thesis Table A.1.
    filter.acceleration_psd: 1.0
    # filter.acceleration_tau_s. unit s. range [0.01, 1000000.0]. symbol tau_a. thesis Table
    # A.2.
    filter.acceleration_tau_s: 3.0
    # filter.compass_bias_psd. unit rad**2/s. range [0.0, 1.0]. symbol u_Theta_b. thesis Table
    # A.1.
    filter.compass_bias_psd: 3.046e-06
    # filter.compass_noise_rms_rad. unit rad. range [0.0, 3.0]. symbol v_Theta. thesis Table
    # A.3.
    filter.compass_noise_rms_rad: 0.0349
    # innovation test: reject when the normalized innovation squared exceeds the chi-square
    # quantile of this probability (1.0 disables). range [0.5, 1.0]. thesis Section 3.3.2.
    filter.gate_probability: 0.9999
    # filter.gps.dgps.lambda_psd. unit m**2/s. range [0.0, 100.0]. symbol u_lambda. thesis
    # Table A.1.
    filter.gps.dgps.lambda_psd: 0.00084
    # filter.gps.dgps.lambda_tau_s. unit s. range [1.0, 10000000.0]. symbol tau_lambda. thesis
    # Table A.2.
    filter.gps.dgps.lambda_tau_s: 321.0
    # filter.gps.dgps.xi_psd. unit m**2/s. range [0.0, 100.0]. symbol u_xi. thesis Table A.1.
    filter.gps.dgps.xi_psd: 0.000185
    # filter.gps.dgps.xi_tau_s. unit s. range [1.0, 100000000.0]. symbol tau_xi. thesis Table
    # A.2.
    filter.gps.dgps.xi_tau_s: 10800.0
    # filter.gps.sa_off.beta_1_s. unit 1/s. range [1e-06, 10.0]. symbol beta_x. thesis Table
    # A.2.
    filter.gps.sa_off.beta_1_s: 0.0165
    # filter.gps.sa_off.psd. unit m**2/s**3. range [0.0, 100.0]. symbol u_x. thesis Table A.1.
    filter.gps.sa_off.psd: 0.00115
    # filter.gps.sa_on.beta_1_s. unit 1/s. range [1e-06, 10.0]. symbol beta_x. thesis Table
    # A.2.
    filter.gps.sa_on.beta_1_s: 0.0165
    # filter.gps.sa_on.psd. unit m**2/s**3. range [0.0, 100.0]. symbol u_x. thesis Table A.1.
    filter.gps.sa_on.psd: 0.00763
    # filter.gps_heading_bias_psd. unit rad**2/s. range [0.0, 1.0]. symbol u_Theta_b. thesis
    # Table A.1.
    filter.gps_heading_bias_psd: 3.046e-10
    # filter.gps_heading_noise_rms_rad. unit rad. range [0.0, 3.0]. symbol v_Theta. thesis
    # Table A.3.
    filter.gps_heading_noise_rms_rad: 0.0349
    # filter.gps_noise_rms_m. unit m. range [0.0, 100.0]. symbol v_px,f, v_py,f. thesis Table
    # A.3.
    filter.gps_noise_rms_m: 1.4
    # random-walk bias psd in (rad/s)^2/s. Reading of Table A.1 (docs/validation.md, gyro
    # entries): a spectral density (the table is one, Eq. 5.8) in V^2/s, the gyro output unit
    # (Eq. 3.1 V_b; its parameters come from the output data of Fig. 3.1, Section 3.2.2; the
    # volts label of Table A.3 cannot belong to the noise), so 2.0821e-11 x K_T^2 =
    # 1.28435e-11 (rad/s)^2/s (Eq. 3.6). The text also allows the printed (rad/s)^2/s; of the
    # two, only V^2/s reproduces Table 6.5 (1.7 against 13.3 points). Alternatives (--set):
    # 2.0821e-11 (as labelled, rad/s), 4.1642e-11 / 2.5687e-11 (a variance per step T, rad/s /
    # V). unit rad**2/s**3. range [0.0, 1.0]. symbol u_omega_b. thesis Table A.1 (2.0821e-11)
    # x K_T^2 (Table A.5); Sections 3.2.2, 3.2.4.
    filter.gyro_bias_psd: 1.28435e-11
    # RMS of one gyro sample per filter period T as the filter assumes it. Reading of Table
    # A.3 (docs/validation.md, Table 6.5): the unit is rad/s (4.71e-4 = the 0.6 mV of Section
    # 3.2.2 x K_T; the volts label is a slip, Table A.6 prints the same number in rad/s); the
    # kind is a spectral density: the gyro noise is in no filter measurement equation
    # (5.26-5.30) but is the white noise of the model equation 5.7, whose Q_f is the discrete
    # form of the spectral density (Section 5.3.1), so the filter takes (4.71e-4)^2 (rad/s)^2
    # s as its psd: per-sample RMS 4.71e-4 / sqrt(T) = 6.66095e-4 at T = 0.5 s (the reference,
    # Table A.6, is the covariance Psi of one sample, Eq. 5.17). Alternatives (--set): 4.71e-4
    # (a per-sample RMS), 3.6992e-4 / 5.2315e-4 (volts x K_T, per sample / psd). unit rad/s.
    # range [0.0, 1.0]. symbol v_omega. thesis Table A.3 (4.71e-4), Sections 3.2.2, 5.3.1 (Eq.
    # 5.7), T = 0.5 s.
    filter.gyro_noise_rms_rad_s: 0.000666095
    # lvnav choice. unit m/s**2. range [0.0, 100.0].
    filter.initial.acceleration_rms_m_s2: 0.5
    # GPS bias states start at the filter model stationary covariance. one of stationary.
    filter.initial.gps_bias: stationary
    # lvnav choice: sqrt of the reference constant-bias variance 1.39e-6. unit rad/s. range
    # [0.0, 1.0].
    filter.initial.gyro_bias_rms_rad_s: 0.0012
    # lvnav choice: sqrt of 0.00762 (compass or GPS-heading bias). unit rad. range [0.0, 4.0].
    filter.initial.heading_bias_rms_rad: 0.0873
    # lvnav choice (5.7 deg). unit rad. range [0.0, 4.0].
    filter.initial.heading_rms_rad: 0.1
    # lvnav choice: the filter model stationary RMS, as a fraction of S_o. range [0.0, 1.0].
    filter.initial.odometer_scale_factor_bias_rms_fraction: 0.0033
    # lvnav choice: about the SA-on GPS error, the filter starts from a first fix. unit m.
    # range [0.0, 100000.0].
    filter.initial.position_rms_m: 30.0
    # lvnav choice. unit m/s. range [0.0, 100.0].
    filter.initial.speed_rms_m_s: 1.0
    # filter.map_noise_rms_m. unit m. range [0.0, 100.0]. symbol v_m. thesis Table A.3.
    filter.map_noise_rms_m: 1.0
    # the filter state the odometer count of an interval is referred to (Eq. 5.28): end =
    # the state at the end of the counted interval, where a real-time EKF is when the count
    # arrives (h = V T - a T^2/2; lvnav); start = at its start, as the thesis prints it
    # (Eq. 3.23; h = V T + a T^2/2; the thesis presets; on a real drive right only with
    # fusion.odometer.delay_s = the count interval). one of end, start. thesis Section 3.4
    # (Eq. 3.23), Eq. 5.28, 5.34, 5.62-5.63 (start).
    filter.odometer_interval_state: end
    # white: the thesis filter, quantization white per interval with RMS
    # filter.odometer_quantization_noise_fraction S_o; phase: the filter carries the pulse
    # phase (state odo_phase, the distance past the last pulse at the last count, uniform with
    # variance S_o^2/12), so consecutive intervals share it and the cumulative count is never
    # in doubt by more than a pulse; the EKF and the sensitivity analysis both substitute it
    # after each count. one of white, phase. thesis Eq. 5.28 (white); Section 3.4, Eq. 3.22
    # (phase).
    filter.odometer_quantization_model: white
    # RMS odometer noise per interval as a fraction of S_o (Table A.3: S_o/3; the triangular
    # distribution of Fig. 3.8 has RMS S/sqrt(6) = 0.408 S). range [0.0, 10.0]. symbol
    # v_odom,f / S_o. thesis Table A.3.
    filter.odometer_quantization_noise_fraction: 0.3333333333
    # u_S_b,f = (fraction S_o)^2 2 / tau_S_b,f. range [0.0, 0.1]. symbol sigma(S_b,f) / S_o.
    # thesis Table A.1.
    filter.odometer_scale_factor_bias_rms_fraction: 0.0033
    # filter.odometer_scale_factor_bias_time_constant_s. unit s. range [1.0, 10000000.0].
    # symbol tau_S_b. thesis Table A.2.
    filter.odometer_scale_factor_bias_time_constant_s: 1800.0
    # filter.odometer_speed_error_rate. unit s. range [-0.01, 0.01]. symbol K_S_b. thesis
    # Table A.2.
    filter.odometer_speed_error_rate: 9.0e-05
    # measurements are buffered this long and applied in stamp order. unit s. range [0.0,
    # 10.0].
    filter.reorder_window_s: 0.2
    # lvnav addition: RMS noise of a wheel-odometry speed (nav_msgs/Odometry twist) when its
    # message carries no usable covariance. unit m/s. range [0.0, 100.0].
    filter.speed_noise_rms_m_s: 0.05
