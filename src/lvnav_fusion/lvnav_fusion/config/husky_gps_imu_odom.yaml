description: >-
  lvnav fuse on the third-party Husky drive (data/bags/husky_gps_imu_odom in the repository):
  yaw rate from /imu/data (the IMU is mounted +90 deg about x, then -90 deg about z, as
  robot_localization's base_link -> imu_link of this bag: its accelerometer reads +g on
  its y axis, and the rate about base_link z, its angular_velocity.y, follows the wheel
  odometry's turn rate with correlation 0.85; the same mount for its orientation, a
  compass input at 30 Hz with compass.enabled: true), speed from
  /husky_velocity_controller/odom twist (message covariance), SBAS fixes from /fix with
  their own covariance; the ENU datum is the first fix. Filter-side values are lvnav's choices for a MEMS IMU and skid-steer
  wheel odometry, not the thesis's (Tables A.1-A.3 describe a 1997 car).
gyro: {enabled: true}
odometer: {enabled: true, nominal_scale_factor_m_per_pulse: 0.2}
# GPS bias states: the thesis's DGPS model (two first-order Gauss-Markov per axis, Tables
# A.1/A.2: tau 321 s and 3 h), with the receiver's covariance (0.8-1.7 m) as R. Measured on
# this bag (docs/validation.md, "The NIS, investigated"): white ~0.11 m plus a second-order
# Gauss-Markov error, beta 0.185 1/s, psd 0.072 m^2/s^3 (gps.mode sa_off); it whitens the
# innovations and is consistent outside one receiver event 28-64 s after the first fix
# (NIS 1.01 there with the innovation test off), but no stationary model represents that
# event, and with the innovation test on it gates more fixes (NIS 1.75 against 1.53;
# validation.md "Why the GPS NIS is outside its bounds"), so it is not the default here.
# The twist speed's white noise is ~0.015 m/s (the message says 0.032).
gps: {enabled: true, mode: dgps}
compass: {enabled: false, rate_hz: 30.0}
gps_heading: {enabled: false}
fusion:
  gyro: {source: imu, topic: /imu/data, imu_axis: z,
         mount_roll_deg: 90.0, mount_pitch_deg: 0.0, mount_yaw_deg: -90.0}
  compass: {topic: /imu/data, mount_roll_deg: 90.0, mount_pitch_deg: 0.0,
            mount_yaw_deg: -90.0}
  odometer: {source: twist, topic: /husky_velocity_controller/odom}
  gps: {topic: /fix, covariance: message}
  speed: {covariance: message}
  datum: first_fix
  output_period_s: 0.1
filter:
  acceleration_psd: 0.1
  gyro_noise_rms_rad_s: 0.0052      # 0.02 rad/s per 30 Hz sample (the message's 4e-4 variance) per T
  gyro_bias_psd: 1.0e-8             # MEMS bias drift: ~1e-3 rad/s in 100 s
  odometer_scale_factor_bias_time_constant_s: 3600.0
  odometer_scale_factor_bias_rms_fraction: 0.05
  odometer_speed_error_rate: 0.0
  initial:
    gyro_bias_rms_rad_s: 0.01
    odometer_scale_factor_bias_rms_fraction: 0.05
