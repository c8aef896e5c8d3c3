description: 'Thesis Section 6.6, Figure 6.12: DGPS baseline with a 20 cm/pulse odometer; fixes denied from 800 s.'
run: {duration_s: 1000.0}
gps: {mode: dgps, outages: [[800.0, 1000.0]]}
odometer: {nominal_scale_factor_m_per_pulse: 0.2}
# the thesis reference model of odometer quantization (Table A.6); lvnav pulse counting: --set analysis.odometer_quantization=exact
analysis: {odometer_quantization: thesis}
# the thesis's odometer row (Eq. 3.23, 5.28 as printed: the count of the T s after sample k, +a T^2/2); lvnav's EKF row: --set filter.odometer_interval_state=end
filter: {odometer_interval_state: start}
