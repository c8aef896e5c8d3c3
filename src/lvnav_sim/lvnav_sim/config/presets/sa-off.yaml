description: 'Thesis baseline (Section 6.2, Table 6.1) with GPS SA off.'
gps: {mode: sa_off}
# the thesis reference model of odometer quantization (Table A.6); lvnav pulse counting: --set analysis.odometer_quantization=exact
analysis: {odometer_quantization: thesis}
