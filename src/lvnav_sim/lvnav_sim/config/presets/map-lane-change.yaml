description: 'Thesis Section 6.7.1, Figures 6.13-6.14: baseline (SA on) plus map-matching as a cross-track measurement; one 3 m lane change at 150 s lasting 10 s; no outage.'
run: {duration_s: 500.0}
trajectory: {kind: lane_change, lane_change_start_s: 150.0, lane_change_duration_s: 10.0, lane_change_offset_m: 3.0}
gps: {mode: sa_on, outages: []}
map_matching: {enabled: true}
# the thesis reference model of odometer quantization (Table A.6); lvnav pulse counting: --set analysis.odometer_quantization=exact
analysis: {odometer_quantization: thesis}
# the thesis's odometer row (Eq. 3.23, 5.28 as printed: the count of the T s after sample k, +a T^2/2); lvnav's EKF row: --set filter.odometer_interval_state=end
filter: {odometer_interval_state: start}
