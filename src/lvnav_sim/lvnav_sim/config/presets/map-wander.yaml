description: 'Thesis Section 6.7.2, Figures 6.15-6.16: baseline (SA on) plus map-matching; the vehicle wanders 30 cm in its lane; period 36 s so that the heading deviation peaks at the thesis''s 0.3 deg (asin(2 pi A / (P V))); no outage.'
run: {duration_s: 600.0}
trajectory: {kind: wander, wander_amplitude_m: 0.3, wander_period_s: 36.0}
gps: {mode: sa_on, outages: []}
map_matching: {enabled: true}
# the thesis reference model of odometer quantization (Table A.6); lvnav pulse counting: --set analysis.odometer_quantization=exact
analysis: {odometer_quantization: thesis}
# the thesis's odometer row (Eq. 3.23, 5.28 as printed: the count of the T s after sample k, +a T^2/2); lvnav's EKF row: --set filter.odometer_interval_state=end
filter: {odometer_interval_state: start}
