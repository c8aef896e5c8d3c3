description: 'Thesis baseline (Section 6.2, Table 6.1): GPS with SA on + rate gyro + odometer, straight road due North at 10 m/s, S_o = 0.20 m/pulse, T = 0.5 s, fixes denied from 1300 s.'
gps: {mode: sa_on}
# the thesis reference model of odometer quantization (Table A.6); lvnav pulse counting: --set analysis.odometer_quantization=exact
analysis: {odometer_quantization: thesis}
