description: 'Thesis Section 6.4.1, Figure 6.8: baseline (SA on) plus a fluxgate compass with 8.0 deg RMS magnetic disturbances (second-order Gauss-Markov, beta 0.715 1/s, Table A.4-A.5); GPS fixes denied from 1300 s.'
gps: {mode: sa_on, outages: [[1300.0, 1500.0]]}
compass: {enabled: true, disturbance_psd: 0.0285}
# the thesis reference model of odometer quantization (Table A.6); lvnav pulse counting: --set analysis.odometer_quantization=exact
analysis: {odometer_quantization: thesis}
# the thesis's odometer row (Eq. 3.23, 5.28 as printed: the count of the T s after sample k, +a T^2/2); lvnav's EKF row: --set filter.odometer_interval_state=end
filter: {odometer_interval_state: start}
