"""Monte Carlo: N seeded simulated runs through a filter, against the truth.

One definition of a run (:mod:`.run`: the simulator with ``run.seed``, the filter's
state after every record stamped at or before a filter step, the truth at that step) and
of each error (:mod:`.errors`: cross and along track about the true heading, speed,
heading, sensor biases), used by every check:

- :mod:`.budget_check`: the budget's predicted RMS against the sample RMS of the runs,
  through the budget's linearized filter (:mod:`.linearized`) and the EKF
  (``lvnav montecarlo``); :mod:`.odometer`: the odometer they read;
- :mod:`.ekf_consistency`: the EKF's NEES/NIS and steady-state accuracy
  (``lvnav montecarlo --check consistency|accuracy``);
- the sweep's Monte Carlo (:func:`lvnav_fusion.sweep.monte_carlo_errors`).

Both filters run vectorized over the runs (issue 15): the EKF as :mod:`.batch_ekf`
(``NavigationEKF`` for N runs) under :mod:`.batch_fusion` (``FusionCore``'s record
handling for N runs on one schedule, :mod:`.streams`), the linearized filter as
:func:`.linearized.linearized_runs`; the same numbers as one run after the other (a test
compares them to 1e-9), a run the batch cannot follow goes through the single filter.
"""
