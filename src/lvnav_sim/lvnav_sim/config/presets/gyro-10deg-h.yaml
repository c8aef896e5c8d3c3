description: 'Thesis Section 6.3.2, Figure 6.3: the "30 deg/h" rate gyro replaced by a "10 deg/h" one: the reference bias-drift RMS divided by 3 (psd / 9; the constant part and the filter model unchanged); outage from 1300 s.'
gps: {mode: sa_on, outages: [[1300.0, 1500.0]]}
gyro: {bias_drift_psd: 3.2667e-18}
# the thesis reference model of odometer quantization (Table A.6); lvnav pulse counting: --set analysis.odometer_quantization=exact
analysis: {odometer_quantization: thesis}
# the thesis's odometer row (Eq. 3.23, 5.28 as printed: the count of the T s after sample k, +a T^2/2); lvnav's EKF row: --set filter.odometer_interval_state=end
filter: {odometer_interval_state: start}
