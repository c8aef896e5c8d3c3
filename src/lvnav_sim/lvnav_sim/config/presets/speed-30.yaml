description: 'Thesis Section 6.5, Tables 6.9-6.10: baseline (SA on) at 30 m/s; 200 s outage from 1300 s (Table 6.9 uses a 200 s outage).'
trajectory: {speed_m_s: 30.0}
gps: {mode: sa_on, outages: [[1300.0, 1500.0]]}
# the thesis reference model of odometer quantization (Table A.6); lvnav pulse counting: --set analysis.odometer_quantization=exact
analysis: {odometer_quantization: thesis}
# the thesis's odometer row (Eq. 3.23, 5.28 as printed: the count of the T s after sample k, +a T^2/2); lvnav's EKF row: --set filter.odometer_interval_state=end
filter: {odometer_interval_state: start}
