description: 'Thesis Section 6.8, Figure 6.17: baseline (SA on) with a 90-degree turn at 1000 s lasting 7 s and a 5 % rate-gyro scale-factor error; GPS available throughout (the thesis states no outage for this run).'
trajectory: {kind: turn90, turn_start_s: 1000.0, turn_duration_s: 7.0, turn_angle_rad: 1.5708}
gyro: {scale_factor_error_fraction: 0.05}
gps: {mode: sa_on, outages: []}
# the thesis reference model of odometer quantization (Table A.6); lvnav pulse counting: --set analysis.odometer_quantization=exact
analysis: {odometer_quantization: thesis}
# the thesis's odometer row (Eq. 3.23, 5.28 as printed: the count of the T s after sample k, +a T^2/2); lvnav's EKF row: --set filter.odometer_interval_state=end
filter: {odometer_interval_state: start}
