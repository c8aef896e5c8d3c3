description: 'The demo scenario: a drive on a real road network (West Oakland, OpenStreetMap) with SA-off GPS, an outage, rate gyro, odometer and compass.'
run: {duration_s: 600.0, real_time_factor: 6.0}
trajectory: {kind: route, map_file: 'package://lvnav_sim/maps/west_oakland.osm.bz2', speed_m_s: 10.0, route_min_length_m: 5000.0}
datum: {latitude_deg: 37.8044, longitude_deg: -122.2950}
gps: {mode: sa_off, outages: [[400.0, 460.0]]}
compass: {enabled: true, disturbance_psd: 0.0}
# make demo runs the nodes at 10x real time. ekf_node merges its inputs in stamp order
# (a topic cannot deliver before its next expected stamp), so an executor backlog no
# longer makes gyro samples stale; the filter's own reorder window only has to absorb
# what is left. Measured (docs/demo.md): with the merge, 0 gyro / 1 odometer / 1 GPS
# rejections in 6001 / 6001 / 1081 inputs; without it, 2028 stale gyro samples at 0.2 s.
filter: {reorder_window_s: 2.0}
# The loop closed (issue 13, docs/demo.md "Closing the loop"): ekf_node fuses
# mapmatch_node's poses. A pose is computed from ekf_node's own output and comes back
# late: measured 0 s median, 1.1 s p90, 7.2 s p99, 9.0 s max of sim time behind the
# filter (600 s drive, 10x, loaded machine), so the pose's own reorder window is 10 s.
map_matching: {enabled: true}
fusion: {mapmatch: {max_lag_s: 15.0}}
