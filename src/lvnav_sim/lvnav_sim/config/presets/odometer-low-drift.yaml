description: 'Thesis Section 6.3.1, Table 6.8: baseline (SA on) with the reference odometer bias drift RMS divided by 3 (0.0033 S_o -> 0.0011 S_o; the filter model unchanged). Use --set gps.mode=sa_off|dgps for the other columns.'
gps: {mode: sa_on, outages: [[1300.0, 1500.0]]}
odometer: {scale_factor_bias_rms_fraction: 0.0011}
# the thesis reference model of odometer quantization (Table A.6); lvnav pulse counting: --set analysis.odometer_quantization=exact
analysis: {odometer_quantization: thesis}
# the thesis's odometer row (Eq. 3.23, 5.28 as printed: the count of the T s after sample k, +a T^2/2); lvnav's EKF row: --set filter.odometer_interval_state=end
filter: {odometer_interval_state: start}
