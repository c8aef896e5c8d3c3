# lvnav system description: every key, its type, unit, thesis symbol and source, the
# allowed range and the default. This file is the one definition of the configuration;
# presets (presets/NAME.yaml) and `--set key=value` override the defaults.
#
# A value may be given as a plain number (in the key's unit) or as a string with a unit
# ("30 deg/h", "8 deg", "20 cm"), converted with pint. Subscripts: r = reference system
# (the true world the simulator produces), f = the Kalman filter's own model.
# Units: 'pulse' is a count (dimensionless); psd = two-sided spectral density.

# --- the run ---------------------------------------------------------------------
run.seed:            {type: int, default: 1, min: 0, doc: seed of every random number of a run}
run.duration_s:      {type: float, unit: s, default: 1500.0, min: 1.0, max: 864000.0, doc: simulated time}
run.filter_period_s: {type: float, unit: s, symbol: T, default: 0.5, min: 0.01, max: 10.0, source: Section 6.1, doc: Kalman filter update period}
run.real_time_factor: {type: float, default: 20.0, min: 0.01, max: 100000.0, doc: 'sim_node: sim seconds per wall second'}

# --- where -----------------------------------------------------------------------
datum.latitude_deg:  {type: float, unit: deg, default: 37.4275, min: -89.0, max: 89.0, doc: geodetic latitude of the ENU origin (map frame)}
datum.longitude_deg: {type: float, unit: deg, default: -122.1697, min: -180.0, max: 180.0, doc: longitude of the ENU origin}
datum.altitude_m:    {type: float, unit: m, default: 30.0, min: -500.0, max: 9000.0, doc: ellipsoidal height of the ENU origin}

# --- the vehicle's motion (truth) --------------------------------------------------
trajectory.kind:     {type: enum, values: [straight, lane_change, wander, turn90, route], default: straight, source: Section 5.2.3, doc: 'straight road due North; lane change; in-lane wander; a 90-degree turn; route following on a road map'}
trajectory.speed_m_s: {type: float, unit: m/s, symbol: V, default: 10.0, min: 0.0, max: 70.0, source: Section 6.5, doc: nominal speed}
trajectory.initial_heading_rad: {type: float, unit: rad, symbol: Theta, default: 0.0, min: -6.2832, max: 6.2832, doc: heading clockwise from North at t = 0}
trajectory.lane_change_start_s: {type: float, unit: s, default: 600.0, min: 0.0, doc: start of the lane change}
trajectory.lane_change_offset_m: {type: float, unit: m, default: 3.0, min: -10.0, max: 10.0, source: Section 6.7.1, doc: lateral displacement (positive = East/right)}
trajectory.lane_change_duration_s: {type: float, unit: s, default: 10.0, min: 0.5, max: 120.0, source: Section 6.7.1, doc: duration of the lane change}
trajectory.wander_amplitude_m: {type: float, unit: m, default: 0.3, min: 0.0, max: 2.0, source: Section 6.7.2, doc: amplitude of slow sinusoidal lateral motion in the lane}
trajectory.wander_period_s: {type: float, unit: s, default: 60.0, min: 1.0, max: 3600.0, source: Section 6.7.2, doc: period of the in-lane wander}
trajectory.turn_start_s: {type: float, unit: s, default: 600.0, min: 0.0, doc: start of the 90-degree turn}
trajectory.turn_angle_rad: {type: float, unit: rad, default: 1.5708, min: -6.2832, max: 6.2832, source: Section 6.8, doc: heading change of the turn (positive = clockwise = right)}
trajectory.turn_duration_s: {type: float, unit: s, default: 7.0, min: 0.5, max: 120.0, source: Section 6.8, doc: duration of the turn}
trajectory.map_file: {type: str, default: '', doc: 'road map for kind=route (.osm, .osm.bz2, .geojson); a package://<pkg>/<file> URI names a file installed with a package (package://lvnav_sim/maps/west_oakland.osm.bz2), other relative paths are resolved against the working directory'}
trajectory.route_min_length_m: {type: float, unit: m, default: 3000.0, min: 10.0, doc: length of the random route to drive}
trajectory.max_lateral_acceleration_m_s2: {type: float, unit: m/s**2, default: 2.0, min: 0.1, max: 9.0, doc: route following slows for turns to stay under this}
trajectory.max_longitudinal_acceleration_m_s2: {type: float, unit: m/s**2, default: 1.5, min: 0.1, max: 9.0, doc: 'route following: speeding up and braking for turns stay under this'}
trajectory.corner_radius_max_m: {type: float, unit: m, default: 200.0, min: 1.0, max: 10000.0, doc: 'route following: corners of the road polyline are rounded with circular arcs of at most this radius (smaller where the legs are short)'}

# --- truth published beside the sensors (lvnav addition) ------------------------------
truth.rate_hz:       {type: float, unit: Hz, default: 10.0, min: 0.1, max: 1000.0, doc: 'rate of /lvnav/truth/fix and /lvnav/truth/odometry'}
truth.errors_rate_hz: {type: float, unit: Hz, default: 1.0, min: 0.01, max: 1000.0, doc: 'rate of /lvnav/truth/sensor_errors (the true error-process values)'}

# --- rate gyro (reference: Eq. 3.1-3.13, 5.44-5.47; Table A.5-A.6) ------------------
gyro.enabled:        {type: bool, default: true, doc: a rate gyro is present}
gyro.rate_hz:        {type: float, unit: Hz, default: 10.0, min: 0.1, max: 1000.0, doc: output sample rate of the simulated gyro}
gyro.nominal_voltage_v: {type: float, unit: V, symbol: V_nominal, default: 2.5, min: 0.0, max: 10.0, source: Section 3.2.4, doc: output at zero rate}
gyro.true_scale_factor_rad_s_per_v: {type: float, unit: rad/s/V, symbol: K_T, default: 0.7854, min: 0.01, max: 10.0, source: Table A.5, doc: true scale factor}
gyro.scale_factor_error_fraction: {type: float, symbol: dK/K_T, default: 0.0, min: -0.5, max: 0.5, source: Eq. 3.5, doc: 'fractional error of the nominal scale factor used to convert volts (K_nominal = K_T (1 + dK/K_T)); the thesis uses 0.01 and 0.05'}
gyro.constant_bias_variance_rad2_s2: {type: float, unit: (rad/s)**2, symbol: 'phi_b,r ~ N(0, .)', default: 1.39e-6, min: 0.0, max: 1.0, source: Table A.5, doc: 'variance of the constant part of the bias (the table prints rad; rad/s is meant; N(m, sigma^2) notation, so this is a variance)'}
gyro.bias_drift_beta_1_s: {type: float, unit: 1/s, symbol: beta_alpha_b,r, default: 2.98e-4, min: 1.0e-9, max: 100.0, source: Table A.5, doc: second-order Gauss-Markov drift parameter}
gyro.bias_drift_psd: {type: float, unit: (rad/s**2)**2/s, symbol: u_alpha_b,r, default: 2.94e-17, min: 0.0, max: 1.0, source: Table A.4, doc: 'spectral density driving the drift; stationary drift RMS = sqrt(psd / (4 beta^3)) = 5.27e-4 rad/s = 109 deg/h with the defaults'}
gyro.noise_rms_rad_s: {type: float, unit: rad/s, symbol: v_omega,r, default: 4.71e-4, min: 0.0, max: 1.0, source: Table A.6, doc: 'white noise RMS of one sample per filter period T (0.6 mV x K_T, Section 3.2.2); faster samples get RMS x sqrt(T / dt)'}

# --- odometer (reference: Eq. 3.21-3.33, 5.43; Table A.4-A.5) ------------------------
odometer.enabled:    {type: bool, default: true, doc: an odometer is present}
odometer.rate_hz:    {type: float, unit: Hz, default: 10.0, min: 0.1, max: 1000.0, doc: rate at which the cumulative pulse count is published}
odometer.nominal_scale_factor_m_per_pulse: {type: float, unit: m, symbol: S_o, default: 0.20, min: 0.001, max: 2.0, source: Section 6.6, doc: nominal distance per pulse (0.01 to 0.20 in the thesis)}
odometer.scale_factor_bias_time_constant_s: {type: float, unit: s, symbol: tau_S_b,r, default: 1800.0, min: 1.0, max: 1.0e7, source: Table A.5, doc: time constant of the scale-factor bias S_b}
odometer.scale_factor_bias_rms_fraction: {type: float, symbol: 'sigma(S_b,r) / S_o', default: 0.0033, min: 0.0, max: 0.1, source: Table A.4, doc: 'stationary RMS of S_b as a fraction of S_o: u = 2 (fraction S_o)^2 / tau; the thesis explores 0.001 to 0.0033'}
odometer.speed_error_rate: {type: float, unit: s, symbol: K_S_b, default: 9.0e-5, min: -0.01, max: 0.01, source: Table A.5, doc: 'speed-dependent scale-factor bias, m/(pulse m/s) (= s with pulse a count): Delta S = S_b + K_S_b V'}

# --- GPS position fixes (Eq. 3.34-3.44, 5.55-5.58; Tables A.4-A.6) ------------------
gps.enabled:         {type: bool, default: true, doc: GPS position fixes are present}
gps.mode:            {type: enum, values: [sa_on, sa_off, dgps], default: sa_on, source: Section 3.5, doc: 'stand-alone with SA on / SA off (second-order Gauss-Markov per axis), or DGPS (two first-order Gauss-Markov per axis)'}
gps.rate_hz:         {type: float, unit: Hz, default: 2.0, min: 0.01, max: 100.0, doc: fix rate (one per filter period by default)}
gps.noise_rms_m:     {type: float, unit: m, symbol: 'v_px,r, v_py,r', default: 1.4, min: 0.0, max: 100.0, source: Table A.6, doc: white noise per axis per fix}
gps.sa_on.beta_1_s:  {type: float, unit: 1/s, symbol: beta_x,r, default: 0.0165, min: 1.0e-6, max: 10.0, source: Table A.5}
gps.sa_on.psd:       {type: float, unit: m**2/s**3, symbol: u_x,r, default: 7.63e-3, min: 0.0, max: 100.0, source: Table A.4, doc: 'printed m^2/s; the second-order model makes it (m/s^2)^2/s; stationary RMS 20.6 m'}
gps.sa_off.beta_1_s: {type: float, unit: 1/s, symbol: beta_x,r, default: 0.0165, min: 1.0e-6, max: 10.0, source: Table A.5}
gps.sa_off.psd:      {type: float, unit: m**2/s**3, symbol: u_x,r, default: 1.15e-3, min: 0.0, max: 100.0, source: Table A.4, doc: stationary RMS 8.0 m}
gps.dgps.lambda_tau_s: {type: float, unit: s, symbol: tau_lambda,r, default: 321.0, min: 1.0, max: 1.0e7, source: Table A.5}
gps.dgps.lambda_psd: {type: float, unit: m**2/s, symbol: u_lambda,r, default: 8.4e-4, min: 0.0, max: 100.0, source: Table A.4, doc: stationary RMS 0.367 m}
gps.dgps.xi_tau_s:   {type: float, unit: s, symbol: tau_xi,r, default: 10800.0, min: 1.0, max: 1.0e8, source: Table A.5}
gps.dgps.xi_psd:     {type: float, unit: m**2/s, symbol: u_xi,r, default: 1.85e-4, min: 0.0, max: 100.0, source: Table A.4, doc: stationary RMS 1.0 m (total DGPS bias 1.07 m)}
gps.outages:         {type: windows, unit: s, default: [[1300.0, 1500.0]], source: Section 6.1, doc: 'list of [start_s, end_s] windows without position fixes'}
gps.blockage.enabled: {type: bool, default: false, doc: random urban blockage (two-state Markov on/off) on top of the scheduled outages}
gps.blockage.mean_visible_s: {type: float, unit: s, default: 60.0, min: 0.1, doc: mean duration of a visible spell}
gps.blockage.mean_blocked_s: {type: float, unit: s, default: 10.0, min: 0.1, doc: mean duration of a blocked spell}

# --- fluxgate compass (Eq. 3.14-3.19, 5.48-5.53; Tables A.4-A.6) --------------------
compass.enabled:     {type: bool, default: false, doc: a fluxgate compass is present}
compass.rate_hz:     {type: float, unit: Hz, default: 2.0, min: 0.01, max: 100.0}
compass.constant_bias_variance_rad2: {type: float, unit: rad**2, symbol: 'theta_o,r ~ N(0, .)', default: 0.00762, min: 0.0, max: 10.0, source: Table A.5}
compass.harmonic_max_rad: {type: float, unit: rad, symbol: 'A, B, C, D ~ U(0, .)', default: 0.0872, min: 0.0, max: 1.0, source: Table A.5, doc: 'heading-dependent bias coefficients are drawn uniform in [0, this]'}
compass.disturbance_beta_1_s: {type: float, unit: 1/s, symbol: beta_eta,r, default: 0.715, min: 1.0e-6, max: 100.0, source: Table A.5}
compass.disturbance_psd: {type: float, unit: rad**2/s**3, symbol: u_eta,r, default: 0.0285, min: 0.0, max: 100.0, source: Table A.4, doc: 'stationary disturbance RMS = 0.1396 rad = 8.0 deg; 0 disables it (the thesis uses 0 and 8 deg)'}
compass.noise_rms_rad: {type: float, unit: rad, symbol: v_Theta,r, default: 0.0349, min: 0.0, max: 3.0, source: Table A.6}

# --- GPS-based heading (Section 3.5.4; Tables A.5-A.6) ------------------------------
gps_heading.enabled: {type: bool, default: false, doc: a two-antenna GPS heading is present}
gps_heading.rate_hz: {type: float, unit: Hz, default: 2.0, min: 0.01, max: 100.0}
gps_heading.constant_bias_variance_rad2: {type: float, unit: rad**2, symbol: 'theta_o,r ~ N(0, .)', default: 0.00762, min: 0.0, max: 10.0, source: Table A.5}
gps_heading.noise_rms_rad: {type: float, unit: rad, symbol: v_Theta,r, default: 0.0349, min: 0.0, max: 3.0, source: Table A.6}
gps_heading.available_during_outage: {type: bool, default: true, source: Section 3.5.4, doc: heading needs one satellite, so it survives position outages}

# --- map-matching as a measurement (Section 4.4.4, 5.2.2) -----------------------------
map_matching.enabled: {type: bool, default: false, doc: a cross-track position measurement from map-matching is fused}
map_matching.reference_noise_rms_m: {type: float, unit: m, symbol: v_m,r, default: 0.0, min: 0.0, max: 100.0, source: Table A.6}

# --- the Kalman filter's own model (Tables A.1-A.3) -----------------------------------
filter.acceleration_tau_s: {type: float, unit: s, symbol: tau_a,f, default: 3.0, min: 0.01, max: 1.0e6, source: Table A.2}
filter.acceleration_psd: {type: float, unit: m**2/s**5, symbol: u_a,f, default: 1.0, min: 0.0, max: 1000.0, source: Table A.1, doc: printed (m/s^2)^2/s}
filter.gyro_bias_psd: {type: float, unit: rad**2/s**3, symbol: u_omega_b,f, default: 1.28435e-11, min: 0.0, max: 1.0, source: 'Table A.1 (2.0821e-11) x K_T^2 (Table A.5); Sections 3.2.2, 3.2.4', doc: 'random-walk bias psd in (rad/s)^2/s. Reading of Table A.1 (docs/validation.md, gyro entries): a spectral density (the table is one, Eq. 5.8) in V^2/s, the gyro output unit (Eq. 3.1 V_b; its parameters come from the output data of Fig. 3.1, Section 3.2.2; the volts label of Table A.3 cannot belong to the noise), so 2.0821e-11 x K_T^2 = 1.28435e-11 (rad/s)^2/s (Eq. 3.6). The text also allows the printed (rad/s)^2/s; of the two, only V^2/s reproduces Table 6.5 (1.7 against 13.3 points). Alternatives (--set): 2.0821e-11 (as labelled, rad/s), 4.1642e-11 / 2.5687e-11 (a variance per step T, rad/s / V)'}
filter.gyro_noise_rms_rad_s: {type: float, unit: rad/s, symbol: v_omega,f, default: 6.66095e-4, min: 0.0, max: 1.0, source: 'Table A.3 (4.71e-4), Sections 3.2.2, 5.3.1 (Eq. 5.7), T = 0.5 s', doc: 'RMS of one gyro sample per filter period T as the filter assumes it. Reading of Table A.3 (docs/validation.md, Table 6.5): the unit is rad/s (4.71e-4 = the 0.6 mV of Section 3.2.2 x K_T; the volts label is a slip, Table A.6 prints the same number in rad/s); the kind is a spectral density: the gyro noise is in no filter measurement equation (5.26-5.30) but is the white noise of the model equation 5.7, whose Q_f is the discrete form of the spectral density (Section 5.3.1), so the filter takes (4.71e-4)^2 (rad/s)^2 s as its psd: per-sample RMS 4.71e-4 / sqrt(T) = 6.66095e-4 at T = 0.5 s (the reference, Table A.6, is the covariance Psi of one sample, Eq. 5.17). Alternatives (--set): 4.71e-4 (a per-sample RMS), 3.6992e-4 / 5.2315e-4 (volts x K_T, per sample / psd)'}
filter.compass_bias_psd: {type: float, unit: rad**2/s, symbol: u_Theta_b,f, default: 3.046e-6, min: 0.0, max: 1.0, source: Table A.1}
filter.gps_heading_bias_psd: {type: float, unit: rad**2/s, symbol: u_Theta_b,f, default: 3.046e-10, min: 0.0, max: 1.0, source: Table A.1}
filter.odometer_scale_factor_bias_time_constant_s: {type: float, unit: s, symbol: tau_S_b,f, default: 1800.0, min: 1.0, max: 1.0e7, source: Table A.2}
filter.odometer_scale_factor_bias_rms_fraction: {type: float, symbol: 'sigma(S_b,f) / S_o', default: 0.0033, min: 0.0, max: 0.1, source: Table A.1, doc: 'u_S_b,f = (fraction S_o)^2 2 / tau_S_b,f'}
filter.odometer_speed_error_rate: {type: float, unit: s, symbol: K_S_b, default: 9.0e-5, min: -0.01, max: 0.01, source: Table A.2}
filter.odometer_quantization_noise_fraction: {type: float, symbol: 'v_odom,f / S_o', default: 0.3333333333, min: 0.0, max: 10.0, source: Table A.3, doc: 'RMS odometer noise per interval as a fraction of S_o (Table A.3: S_o/3; the triangular distribution of Fig. 3.8 has RMS S/sqrt(6) = 0.408 S)'}
filter.odometer_quantization_model: {type: enum, values: [white, phase], default: white, source: 'Eq. 5.28 (white); Section 3.4, Eq. 3.22 (phase)', doc: 'white: the thesis filter, quantization white per interval with RMS filter.odometer_quantization_noise_fraction S_o; phase: the filter carries the pulse phase (state odo_phase, the distance past the last pulse at the last count, uniform with variance S_o^2/12), so consecutive intervals share it and the cumulative count is never in doubt by more than a pulse; the EKF and the sensitivity analysis both substitute it after each count'}
filter.odometer_interval_state: {type: enum, values: [end, start], default: end, source: 'Section 3.4 (Eq. 3.23), Eq. 5.28, 5.34, 5.62-5.63 (start)', doc: 'the filter state the odometer count of an interval is referred to (Eq. 5.28): end = the state at the end of the counted interval, where a real-time EKF is when the count arrives (h = V T - a T^2/2; lvnav, the default); start = the state at its start, as the thesis prints it (the count of the T seconds after sample k, Eq. 3.23; h = V T + a T^2/2; every thesis preset). The two differ in the speed estimate only (at sample k the speed is extrapolated half an interval past the last count, or bracketed by two counts: Table 6.11, docs/validation.md); at constant true speed (the thesis presets) they are the same filter fed the same data; on a real drive start is right only with the count applied at the start of its interval (fusion.odometer.delay_s = the count interval)'}
filter.gps_noise_rms_m: {type: float, unit: m, symbol: 'v_px,f, v_py,f', default: 1.4, min: 0.0, max: 100.0, source: Table A.3}
filter.gps.sa_on.beta_1_s: {type: float, unit: 1/s, symbol: beta_x,f, default: 0.0165, min: 1.0e-6, max: 10.0, source: Table A.2}
filter.gps.sa_on.psd: {type: float, unit: m**2/s**3, symbol: u_x,f, default: 7.63e-3, min: 0.0, max: 100.0, source: Table A.1}
filter.gps.sa_off.beta_1_s: {type: float, unit: 1/s, symbol: beta_x,f, default: 0.0165, min: 1.0e-6, max: 10.0, source: Table A.2}
filter.gps.sa_off.psd: {type: float, unit: m**2/s**3, symbol: u_x,f, default: 1.15e-3, min: 0.0, max: 100.0, source: Table A.1}
filter.gps.dgps.lambda_tau_s: {type: float, unit: s, symbol: tau_lambda,f, default: 321.0, min: 1.0, max: 1.0e7, source: Table A.2}
filter.gps.dgps.lambda_psd: {type: float, unit: m**2/s, symbol: u_lambda,f, default: 8.4e-4, min: 0.0, max: 100.0, source: Table A.1}
filter.gps.dgps.xi_tau_s: {type: float, unit: s, symbol: tau_xi,f, default: 10800.0, min: 1.0, max: 1.0e8, source: Table A.2}
filter.gps.dgps.xi_psd: {type: float, unit: m**2/s, symbol: u_xi,f, default: 1.85e-4, min: 0.0, max: 100.0, source: Table A.1}
filter.compass_noise_rms_rad: {type: float, unit: rad, symbol: v_Theta,f, default: 0.0349, min: 0.0, max: 3.0, source: Table A.3}
filter.gps_heading_noise_rms_rad: {type: float, unit: rad, symbol: v_Theta,f, default: 0.0349, min: 0.0, max: 3.0, source: Table A.3}
filter.map_noise_rms_m: {type: float, unit: m, symbol: v_m,f, default: 1.0, min: 0.0, max: 100.0, source: Table A.3}
filter.speed_noise_rms_m_s: {type: float, unit: m/s, default: 0.05, min: 0.0, max: 100.0, doc: 'lvnav addition: RMS noise of a wheel-odometry speed (nav_msgs/Odometry twist) when its message carries no usable covariance'}
# initial covariance: the thesis gives none (spec README); these are lvnav's choice.
filter.initial.position_rms_m: {type: float, unit: m, default: 30.0, min: 0.0, max: 1.0e5, doc: 'lvnav choice: about the SA-on GPS error, the filter starts from a first fix'}
filter.initial.speed_rms_m_s: {type: float, unit: m/s, default: 1.0, min: 0.0, max: 100.0, doc: lvnav choice}
filter.initial.acceleration_rms_m_s2: {type: float, unit: m/s**2, default: 0.5, min: 0.0, max: 100.0, doc: lvnav choice}
filter.initial.heading_rms_rad: {type: float, unit: rad, default: 0.1, min: 0.0, max: 4.0, doc: lvnav choice (5.7 deg)}
filter.initial.gyro_bias_rms_rad_s: {type: float, unit: rad/s, default: 1.2e-3, min: 0.0, max: 1.0, doc: 'lvnav choice: sqrt of the reference constant-bias variance 1.39e-6'}
filter.initial.heading_bias_rms_rad: {type: float, unit: rad, default: 0.0873, min: 0.0, max: 4.0, doc: 'lvnav choice: sqrt of 0.00762 (compass or GPS-heading bias)'}
filter.initial.odometer_scale_factor_bias_rms_fraction: {type: float, default: 0.0033, min: 0.0, max: 1.0, doc: 'lvnav choice: the filter model stationary RMS, as a fraction of S_o'}
filter.initial.gps_bias: {type: enum, values: [stationary], default: stationary, doc: 'GPS bias states start at the filter model stationary covariance'}
filter.gate_probability: {type: float, default: 0.9999, min: 0.5, max: 1.0, source: Section 3.3.2, doc: 'innovation test: reject when the normalized innovation squared exceeds the chi-square quantile of this probability (1.0 disables)'}
filter.reorder_window_s: {type: float, unit: s, default: 0.2, min: 0.0, max: 10.0, doc: measurements are buffered this long and applied in stamp order}

# --- the error budget's reference (lvnav_fusion.analysis.reference_system; the simulator always counts pulses) ---
analysis.odometer_quantization: {type: enum, values: [exact, thesis], default: exact, symbol: 'd_k (exact), v_odom,r (thesis)', source: 'Section 3.4, Eq. 3.22-3.25 (exact); Table A.6 (thesis)', doc: 'odometer quantization of the budget reference: exact = pulse counting, D_meas - D_true = d_k - d_k-1 with d_k ~ U(0, S_o) independent per sample (correlated intervals, telescoping; lvnav, the default for non-thesis presets and recorded drives); thesis = Table A.6 white noise of RMS S_o/3 per interval (the thesis reference system; every thesis preset sets it)'}

# --- input limits: the physical range of every input (lvnav_fusion; docs/input_limits.md)
limits.gyro_full_scale_rad_s: {type: float, unit: rad/s, default: 1.5708, min: 0.01, max: 100.0, source: Section 3.2, doc: 'full-scale range of the rate gyro (Gyrostar, Gyrochip: 90 deg/s); a sample beyond +-this (volts via the nominal scale factor and null voltage, Eq. 3.3, or an Imu rate) is rejected as out_of_range and the last good rate stays held'}
limits.max_yaw_rate_rad_s: {type: float, unit: rad/s, default: 1.5, min: 0.01, max: 100.0, doc: 'lvnav choice: the largest yaw rate of the vehicle; a gyro sample within full scale but beyond this is rejected as implausible (route following in the simulator reaches sqrt(a_lat / r) = 1.41 rad/s at its tightest 1 m corner)'}
limits.max_speed_m_s: {type: float, unit: m/s, default: 100.0, min: 0.1, max: 1000.0, doc: 'the largest speed of the vehicle; an odometer distance over its interval or a twist speed beyond this is rejected as implausible'}
fusion.max_records_per_period: {type: int, default: 2, min: 0, max: 1000, doc: 'a fix, heading or twist speed is rejected as too_fast when its input already has this many records (accepted or not) within one sensor period (1 / gps.rate_hz, compass.rate_hz, gps_heading.rate_hz, odometer.rate_hz) of it: a burst (each update counts as independent information); a stream up to about twice its configured rate passes; 0 disables'}
fusion.restart_confirm_s: {type: float, unit: s, default: 1.0, min: 0.0, max: 1.0e4, doc: 'records more than fusion.reset_jump_s behind the newest stamp are stale; the filter resets (the source restarted, a bag looping) only when such records span this much of their own time while no newer record arrives'}

# --- the fusion node / offline fusion (lvnav_fusion: inputs, time handling) -----------
fusion.gyro.source: {type: enum, values: [volts, imu, odometry], default: volts, doc: 'heading-rate input: raw gyro volts (geometry_msgs/Vector3Stamped, Eq. 3.3), sensor_msgs/Imu angular_velocity (about fusion.gyro.imu_axis, CCW+, REP-103) or a nav_msgs/Odometry twist.twist.angular.z (a wheel odometry''s yaw rate, CCW+; robots without an IMU); gyro.enabled false: none'}
fusion.gyro.covariance: {type: enum, values: [model, message], default: model, doc: 'noise of the heading-rate input: the filter model (filter.gyro_noise_rms_rad_s) or the message variance (Imu angular_velocity_covariance of the axis, Odometry twist covariance [5][5], when positive), taken as the spectral density variance x the interval since the previous sample'}
fusion.gyro.topic: {type: str, default: /lvnav/gyro/volts, doc: topic of the heading-rate input}
fusion.gyro.imu_axis: {type: enum, values: [z, y, x, -z, -y, -x], default: z, doc: 'the Imu angular_velocity component that points up (z for REP-103 base_link; a rotated IMU: the axis its accelerometer sees +g on)'}
fusion.odometer.source: {type: enum, values: [pulses, twist], default: pulses, doc: 'distance input: cumulative pulse count (sensor_msgs/JointState) or nav_msgs/Odometry twist.linear.x (speed); odometer.enabled false: none'}
fusion.odometer.topic: {type: str, default: /lvnav/odometer/pulses, doc: topic of the distance/speed input}
fusion.gps.topic: {type: str, default: /lvnav/gps/fix, doc: 'sensor_msgs/NavSatFix position fixes (gps.enabled)'}
fusion.gps.covariance: {type: enum, values: [model, message], default: model, doc: 'R of a fix: the filter model (filter.gps_noise_rms_m, bias states carry the rest) or the message position_covariance (when its type is not UNKNOWN)'}
fusion.compass.topic: {type: str, default: /lvnav/compass/heading, doc: 'sensor_msgs/Imu orientation = compass yaw (compass.enabled)'}
fusion.gps_heading.topic: {type: str, default: /lvnav/gps/heading, doc: 'sensor_msgs/Imu orientation = GPS-based yaw (gps_heading.enabled)'}
fusion.heading.covariance: {type: enum, values: [model, message], default: model, doc: 'R of a heading: the filter model or the message orientation_covariance yaw entry'}
fusion.speed.covariance: {type: enum, values: [model, message], default: message, doc: 'R of a twist speed: filter.speed_noise_rms_m_s or the message twist covariance (when positive)'}
fusion.mapmatch.topic: {type: str, default: /lvnav/mapmatch/pose, doc: 'geometry_msgs/PoseWithCovarianceStamped map-matched position (map_matching.enabled); its covariance is used'}
fusion.datum: {type: enum, values: [config, first_fix], default: config, doc: 'ENU origin of the map frame: datum.* or the first valid fix (fusing a bag from elsewhere)'}
fusion.reset_jump_s: {type: float, unit: s, default: 3.0, min: 0.0, max: 1.0e6, doc: 'a record this much older than the newest stamp may mean the source restarted (a bag looping): the filter resets if fusion.restart_confirm_s confirms it, else the record is stale'}
fusion.max_future_s: {type: float, unit: s, default: 0.5, min: 0.0, max: 1.0e6, doc: 'records stamped more than this ahead of the receiver clock are rejected (future)'}
fusion.init_distance_m: {type: float, unit: m, default: 10.0, min: 0.1, max: 1.0e4, doc: 'without a heading sensor the filter starts from the course between two fixes this far apart'}
fusion.output_period_s: {type: float, unit: s, default: 0.1, min: 0.0, max: 60.0, doc: 'offline fusion writes an estimate this often (filter time); 0: after every input'}

# --- real robots (issue 12): start-up, latency, mounting, aiding, recovery (docs/fusion.md) ---
fusion.aiding_timeout_s: {type: float, unit: s, default: 10.0, min: 0.0, max: 1.0e6, doc: 'with no position fix or map-matched pose accepted for this long (or none yet: dead reckoning in odom), the filter is unaided and the states only position aiding observes (the odometer scale-factor bias: wheel speed alone observes only V (1 - S_b / S_o), Eq. 5.28) are consider states (Schmidt): speed and odometer updates leave them unchanged and their covariance stays exact; 0: never'}
fusion.gps.reset_after_s: {type: float, unit: s, default: 7.0, min: 0.0, max: 1.0e6, doc: 'fixes rejected by the innovation test for this long (from the first rejected one, none accepted since) reset the position and its covariance to the fix and re-open the heading variance (filter.initial.heading_rms_rad), PX4-style (EKF2 reset_timeout_max, 7 s); counted as reset on /diagnostics; 0: never'}
fusion.gyro.delay_s: {type: float, unit: s, default: 0.0, min: 0.0, max: 10.0, doc: 'latency of the yaw-rate input: a record stamped t describes the vehicle at t - delay_s (the core applies it there and replays the later records; the reorder window grows by the largest delay)'}
fusion.odometer.delay_s: {type: float, unit: s, default: 0.0, min: 0.0, max: 10.0, doc: 'latency of the odometer / wheel-speed input (as fusion.gyro.delay_s)'}
fusion.gps.delay_s: {type: float, unit: s, default: 0.0, min: 0.0, max: 10.0, doc: 'latency of the fixes (a logger stamping positions ~0.5 s late: 0.5; as fusion.gyro.delay_s)'}
fusion.compass.delay_s: {type: float, unit: s, default: 0.0, min: 0.0, max: 10.0, doc: 'latency of the compass heading input (as fusion.gyro.delay_s)'}
fusion.gps_heading.delay_s: {type: float, unit: s, default: 0.0, min: 0.0, max: 10.0, doc: 'latency of the GPS heading input (as fusion.gyro.delay_s)'}
fusion.mapmatch.delay_s: {type: float, unit: s, default: 0.0, min: 0.0, max: 10.0, doc: 'latency of the map-matched pose input (as fusion.gyro.delay_s)'}
fusion.mapmatch.max_lag_s: {type: float, unit: s, default: 5.0, min: 0.0, max: 30.0, doc: 'how far (data time) behind the newest stamp a map-matched pose may arrive and still be fused at its stamp (the core rewinds and replays: robot_localization smooth_lagged_data / history_length); the pose is computed from the filter output, so it always arrives after it (make demo at 6x real time: pose lag p99 0.13-0.64 s, max 2.1 s; at 10x up to 15 s, which the demo preset sets); 0: filter.reorder_window_s. Older poses are stale and never restart the filter'}
fusion.compass.source: {type: enum, values: [imu, odometry], default: imu, doc: 'the message of the compass input on fusion.compass.topic: sensor_msgs/Imu orientation, or the pose orientation of a nav_msgs/Odometry (its yaw; the compass bias state takes the odometry frame''s yaw offset)'}
fusion.gps_heading.source: {type: enum, values: [imu, odometry], default: imu, doc: 'the message of the GPS heading input (as fusion.compass.source)'}
fusion.gyro.mount_roll_deg: {type: float, unit: deg, default: 0.0, min: -360.0, max: 360.0, doc: 'rotation of the Imu frame of the yaw-rate input relative to base_link, as tf2_ros static_transform_publisher takes it (R = Rz(yaw) Ry(pitch) Rx(roll), v_base = R v_imu): the yaw rate is the angular velocity about base_link z (then fusion.gyro.imu_axis of it). A Clearpath Husky: roll 90, yaw -90'}
fusion.gyro.mount_pitch_deg: {type: float, unit: deg, default: 0.0, min: -360.0, max: 360.0, doc: 'see fusion.gyro.mount_roll_deg'}
fusion.gyro.mount_yaw_deg: {type: float, unit: deg, default: 0.0, min: -360.0, max: 360.0, doc: 'see fusion.gyro.mount_roll_deg'}
fusion.compass.mount_roll_deg: {type: float, unit: deg, default: 0.0, min: -360.0, max: 360.0, doc: 'rotation of the Imu frame of the compass (orientation) input relative to base_link (as fusion.gyro.mount_roll_deg): base_link orientation = q_imu q_mount^-1, heading = pi/2 - its yaw'}
fusion.compass.mount_pitch_deg: {type: float, unit: deg, default: 0.0, min: -360.0, max: 360.0, doc: 'see fusion.compass.mount_roll_deg'}
fusion.compass.mount_yaw_deg: {type: float, unit: deg, default: 0.0, min: -360.0, max: 360.0, doc: 'see fusion.compass.mount_roll_deg'}
fusion.gps_heading.mount_roll_deg: {type: float, unit: deg, default: 0.0, min: -360.0, max: 360.0, doc: 'rotation of the Imu frame of the GPS heading input relative to base_link (as fusion.compass.mount_roll_deg)'}
fusion.gps_heading.mount_pitch_deg: {type: float, unit: deg, default: 0.0, min: -360.0, max: 360.0, doc: 'see fusion.gps_heading.mount_roll_deg'}
fusion.gps_heading.mount_yaw_deg: {type: float, unit: deg, default: 0.0, min: -360.0, max: 360.0, doc: 'see fusion.gps_heading.mount_roll_deg'}
