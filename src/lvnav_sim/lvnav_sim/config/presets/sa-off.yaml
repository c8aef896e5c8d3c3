description: 'Thesis baseline (Section 6.2, Table 6.1) with GPS SA off.'
gps: {mode: sa_off}
# the thesis reference model of odometer quantization (Table A.6); lvnav pulse counting: --set analysis.odometer_quantization=exact
analysis: {odometer_quantization: thesis}
# the thesis's odometer row (Eq. 3.23, 5.28 as printed: the count of the T s after sample k, +a T^2/2); lvnav's EKF row: --set filter.odometer_interval_state=end
filter: {odometer_interval_state: start}
