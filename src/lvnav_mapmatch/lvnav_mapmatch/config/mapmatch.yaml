# mapmatch_node parameters with their defaults (ros2 run lvnav_mapmatch mapmatch_node
#   --ros-args --params-file mapmatch.yaml). Same names as lvnav_mapmatch.matcher.MatcherParams;
# docs/mapmatch.md explains each decision. test_node_parameters.py keeps this file in step.
mapmatch_node:
  ros__parameters:
    map_file: ''                  # OSM (.osm, .osm.bz2) or GeoJSON road map
    datum_lat_deg: .nan           # ENU origin of frame map (NaN: the map centre,
    #                               which must then equal the fusion datum)
    datum_lon_deg: .nan
    max_segment_length_m: 20.0    # the map is cut into segments of at most this, m
    frame_id: map                 # expected odometry frame and published pose frame
    marker_radius_m: 150.0        # roads drawn within this radius of the vehicle, m
    marker_period_s: 0.5          # markers at most this often (message time), s
    queue_depth: 1000             # odometry subscription keep-last depth (bursts up to this are kept)
    match_period_s: 0.0           # skip estimates less than this after the last one taken (data s; 0: none)
    min_confidence: .nan          # publish a locked match only at this confidence (NaN: lock_confidence)
    psi_x: 0.2                    # Eq. 4.1 weight of the East error, 1/m (5 m costs 1)
    psi_y: 0.2                    # Eq. 4.1 weight of the North error, 1/m
    psi_xy: 0.0                   # Eq. 4.1 cross term psi_xy^2 eps_x eps_y, 1/m
    psi_theta: 3.8197186342054885 # Eq. 4.1/4.4 heading weight, 1/rad (1/(15 deg))
    psi_d: 3.0                    # one-way violation weight (costs psi_d^2)
    psi_c: 2.0                    # weight of a jump to an unconnected road
    psi_p: 0.5                    # weight of the correction size against the estimate covariance
    lam: 0.7                      # lambda of Eq. 4.11-4.13, in [0, 1]
    init_radius_m: 120.0          # initial candidates: road points within this radius, m
    init_spacing_m: 10.0          # initial candidates: spacing along the roads, m
    search_radius_m: 30.0         # road points searched around each corrected position, m
    no_road_cost: 36.0            # cost when no road lies within the search radius
    eliminate_margin: 40.0        # eliminate a correction when S - S* exceeds this
    merge_distance_m: 2.0         # merge corrections closer than this, m
    max_candidates: 400           # at most this many live candidates
    connect_hops: 4               # segments within this many graph steps count as connected
    min_speed_m_s: 1.0            # no heading / one-way terms below this speed, m/s
    turn_rate_ref_rad_s: 0.08726646259971647  # heading weight / (1 + (turn rate / this)^2), rad/s
    cost_spacing_m: 5.0           # cost weight = distance moved / this, m
    map_sigma_m: 3.0              # map + lane error added to the estimate covariance, m
    default_position_sigma_m: 30.0  # position sigma when the estimate has no covariance, m
    confidence_temperature: 5.0   # confidence ~ exp(-(S - S*) / (2 T))
    lock_min_updates: 5           # no lock before this many updates since initialization
    lock_confidence: 0.9          # lock when the confidence reaches this
    lock_max_candidates: 1        # or when at most this many candidates remain
    unlock_confidence: 0.5        # drop the lock when the confidence falls below this
    lock_cost: 3.0                # no lock while the best recent cost exceeds this
    offroad_cost: 6.0             # off road when the best recent cost exceeds this
    recent_alpha: 0.3             # weight of the exponential average of the recent cost
    cross_track_sigma_m: 2.0      # published covariance: sigma across the road, m
    along_track_sigma_m: 30.0     # published covariance: sigma along the road (at least), m
    standstill_switch_cost: 0.5   # D11: cost of a way switch without movement (scaled by 1 - movement)
    # input gate (lvnav_mapmatch.ros.input_gate.GateParams; docs/mapmatch.md "Bad input")
    max_future_s: 1.0             # reject stamps more than this ahead of the node clock, s
    max_stamp_gap_s: 60.0         # reject stamps more than this after the last accepted one, s
    outlier_distance_m: 200.0     # reject a jump this much beyond the distance drivable since, m
    restart_after: 5              # this many consecutive consistent rejected inputs re-initialize
