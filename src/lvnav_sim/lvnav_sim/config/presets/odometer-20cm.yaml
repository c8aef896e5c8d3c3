description: 'Thesis Section 6.6, Table 6.11: baseline (SA on) with a 20 cm/pulse odometer; outage from 1300 s.'
gps: {mode: sa_on, outages: [[1300.0, 1500.0]]}
odometer: {nominal_scale_factor_m_per_pulse: 0.2}
# the thesis reference model of odometer quantization (Table A.6); lvnav pulse counting: --set analysis.odometer_quantization=exact
analysis: {odometer_quantization: thesis}
# the thesis's odometer row (Eq. 3.23, 5.28 as printed: the count of the T s after sample k, +a T^2/2); lvnav's EKF row: --set filter.odometer_interval_state=end
filter: {odometer_interval_state: start}
