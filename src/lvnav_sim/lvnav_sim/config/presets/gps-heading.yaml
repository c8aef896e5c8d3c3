description: 'Thesis Section 6.4.2, Figure 6.10: baseline (SA on) plus a two-antenna GPS heading (kept during the outage, Section 3.5.4); position fixes denied from 800 s (the figure starts at 700 s; 200 s outage as in Table 6.9).'
run: {duration_s: 1000.0}
gps: {mode: sa_on, outages: [[800.0, 1000.0]]}
gps_heading: {enabled: true}
# the thesis reference model of odometer quantization (Table A.6); lvnav pulse counting: --set analysis.odometer_quantization=exact
analysis: {odometer_quantization: thesis}
# the thesis's odometer row (Eq. 3.23, 5.28 as printed: the count of the T s after sample k, +a T^2/2); lvnav's EKF row: --set filter.odometer_interval_state=end
filter: {odometer_interval_state: start}
