"""EKF speed: core cycles per second, offline fusion of a one-hour drive, Monte Carlo.

- ``ekf_cycles``: one cycle = a 0.1 s prediction with the gyro rate (Eq. 5.3-5.16,
  exact Phi/Q) + one gated GPS update (Joseph form), on the 11-state SA-on baseline.
  Baseline: ``filterpy.kalman.ExtendedKalmanFilter`` running the same matrices
  (``predict`` + ``update``, no gate), measured here. Aim (issue 15): 50,000 cycles/s.
  The fix is the filter's own position plus white noise while the filter estimates
  an SA bias: after a few hundred cycles the gate rejects most of them (the count
  fused is in the 'what' text). ``ekf_cycles_all_fused``: the same with the fix
  ``h(x)`` plus the noise, every update fused (like filterpy, which does not gate).
  ``ekf_cycles_jittered``: ``ekf_cycles`` with the steps of real stamps, 0.1 s
  ``(1 + 0.01 u)``, ``u`` uniform(-1, 1) seeded (every step a float not seen before:
  the discretization computed each cycle, not looked up); baseline ``ekf_cycles``.
  ``ekf_transition_new_step``: the cost of that discretization alone, the rotation bases
  of a step not seen before (``FilterModel._rotation_basis``: closed forms and gather in
  one compiled call, ``estimator/discretize.py``), best of three rounds of 20,000 steps;
  baseline the same for the step seen before (a cache lookup).
  Each the best of three rounds, the four alternated in each round; the 'what' text
  gives the rate in CPU time too (the process's own time: fairer on a loaded machine).
  The filter's arithmetic is compiled (``estimator/ekf_kernels.py``, numba).
- ``ekf_first_cycle_fresh_process``: a new Python process imports the filter and runs one
  predict + GPS + compass update, numba's disk cache warm (what every node start and test
  process pays); baseline = the same with an empty cache (``NUMBA_CACHE_DIR`` a new
  directory: the kernels compiled, as after an edit of ``ekf_kernels.py``).
- ``montecarlo_sa_off_100``: ``lvnav montecarlo --preset sa-off --runs 100`` (the
  default: both filters, one process, 1500 s runs, the budget included), the EKF
  vectorized over the runs (``montecarlo.batch_fusion``). Aim (issue 15): under 20 s.
  ``montecarlo_ekf_batched_vs_looped``: the EKF part alone (simulation and the odometer
  model included) over the same 20 seeds, batched against one filter after the other,
  in this process; the two agree to 1e-9 (checked here, ``max_difference``).
- ``ekf_offline_hour``: ``FusionCore`` over a simulated one-hour thesis baseline drive
  (gyro and odometer 10 Hz, GPS 2 Hz, outage 1300-1500 s; 79k records), the simulation
  itself not timed. Aim: under 3 s.
- The node latency (``ekf_node`` against a relay floor): ``bench_latency.py``.

    python bench/bench_ekf.py      (or make bench)
"""

from __future__ import annotations

import math
import time

import numpy as np

from lvnav_fusion.estimator.ekf import NavigationEKF
from lvnav_fusion.estimator.filter_model import FilterModel
from lvnav_fusion.estimator.fusion import FusionCore, records_from_simulation
from lvnav_sim.config import load_config


def _ours(model: FilterModel, x0: np.ndarray, noise: np.ndarray, consistent: bool,
          dts: list[float] | None = None) -> tuple[float, float, int]:
    """``(cycles/s, cycles per CPU second, updates fused)`` of ``NavigationEKF`` over
    ``noise``'s rows, each cycle's step ``dts[k]`` (default 0.1 s)."""
    H = model.measure('gps', x0)[1]
    ekf = NavigationEKF(model, x0)
    fused = 0
    steps = [0.1] * len(noise) if dts is None else dts
    t0, c0 = time.perf_counter(), time.process_time()
    for k in range(len(noise)):
        ekf.predict(1e-3, steps[k])
        fused += ekf.update('gps', (H @ ekf.x if consistent else ekf.x[:2])
                            + noise[k]).accepted
    return (len(noise) / (time.perf_counter() - t0), len(noise) / (time.process_time() - c0),
            fused)


def _filterpy(model: FilterModel, x0: np.ndarray, noise: np.ndarray) -> float:
    """Cycles/s of filterpy's EKF with the same matrices (no gate, linear mean)."""
    from filterpy.kalman import ExtendedKalmanFilter

    ref = ExtendedKalmanFilter(dim_x=model.n, dim_z=2)
    ref.x, ref.P = x0.reshape(-1, 1), model.initial_covariance()
    R = model.default_R('gps')
    t0 = time.perf_counter()
    for k in range(len(noise)):
        Phi, Q, _ = model.transition(ref.x[:, 0], 1e-3, 0.1)
        ref.F, ref.Q = Phi, Q
        ref.predict()
        h, H = model.measure('gps', ref.x[:, 0])
        ref.update((ref.x[:2, 0] + noise[k]).reshape(-1, 1), lambda _x, H=H: H,
                   lambda _x, h=h: h.reshape(-1, 1), R=R)
    return len(noise) / (time.perf_counter() - t0)


def _jittered_steps(n: int) -> list[float]:
    """``n`` steps of 0.1 s with real-world stamp jitter, ``0.1 (1 + 0.01 u)``, ``u``
    uniform in (-1, 1), seeded: every step a float not seen before."""
    u = np.random.default_rng(2).uniform(-1.0, 1.0, n)
    return (0.1 * (1.0 + 0.01 * u)).tolist()


def _new_step_us(rounds: int = 3) -> tuple[float, float]:
    """``(us per new step, us per step seen before)`` of ``FilterModel._rotation_basis``
    on the sa-on model, each the best of ``rounds`` rounds of 20,000 calls."""
    model = FilterModel.from_config(load_config('sa-on'))
    steps = _jittered_steps(20000 * (rounds + 1))
    same = [0.1] * 20000
    best = [math.inf, math.inf]
    for r in range(rounds + 1):               # the first round loads the kernels
        for i, dts in enumerate((steps[r * 20000:(r + 1) * 20000], same)):
            t0 = time.perf_counter()
            for dt in dts:
                model._rotation_basis(dt)
            if r:
                best[i] = min(best[i], (time.perf_counter() - t0) / len(dts) * 1e6)
    return best[0], best[1]


def _cycles(rounds: int = 3) -> tuple[list[float], int]:
    """``([cycles/s, the same per CPU s, both with every update fused, filterpy's
    cycles/s, cycles/s and per CPU s with jittered steps], updates fused of 20,000)``:
    each the best of ``rounds`` rounds, the four alternated (a loaded machine slows them
    alike)."""
    model = FilterModel.from_config(load_config('sa-on'))
    x0 = np.zeros(model.n)
    x0[2] = 10.0
    noise = np.random.default_rng(1).normal(0.0, 1.4, (20000, 2))
    jittered = _jittered_steps(len(noise))
    _ours(model, x0, noise[:10], consistent=True)      # the kernels loaded (or compiled)
    best = [0.0] * 7
    for _ in range(rounds):
        gated, gated_cpu, fused = _ours(model, x0, noise, consistent=False)
        rates = (gated, gated_cpu, *_ours(model, x0, noise[:10000], consistent=True)[:2],
                 _filterpy(model, x0, noise[:5000]),
                 *_ours(model, x0, noise, consistent=False, dts=jittered)[:2])
        best = [max(b, r) for b, r in zip(best, rates, strict=True)]
    return best, fused


_FIRST_CYCLE = """
import json, sys, time
t0, c0 = time.perf_counter(), time.process_time()
import numpy as np
from lvnav_fusion.estimator.ekf import NavigationEKF
from lvnav_fusion.estimator.filter_model import FilterModel
from lvnav_sim.config import load_config
model = FilterModel.from_config(load_config('sa-on', overrides={'compass.enabled': True}))
x0 = np.zeros(model.n)
x0[2] = 10.0
ekf = NavigationEKF(model, x0)           # (imports scipy.stats for the gate threshold)
t1, c1 = time.perf_counter(), time.process_time()
ekf.predict(1e-3, 0.1)
ekf.update('gps', ekf.x[:2] + 0.5)
ekf.update('compass', [ekf.x[4] + 0.01])
t2, c2 = time.perf_counter(), time.process_time()
json.dump({'total_s': t2 - t0, 'cpu_s': c2 - c0, 'cycle_s': t2 - t1, 'cycle_cpu_s': c2 - c1},
          sys.stdout)
"""


def _first_cycle(cache_dir: str | None) -> dict[str, float]:
    """:data:`_FIRST_CYCLE` in a new process (``NUMBA_CACHE_DIR=cache_dir`` if given)."""
    import json
    import os
    import subprocess
    import sys

    env = dict(os.environ)
    if cache_dir is not None:
        env['NUMBA_CACHE_DIR'] = cache_dir
    out = subprocess.run([sys.executable, '-c', _FIRST_CYCLE], env=env, check=True,
                         capture_output=True, text=True, timeout=600).stdout
    return json.loads(out)


def _jit_cost() -> dict[str, dict]:
    """A fresh process's import + first cycle with the disk cache, and with none."""
    import tempfile

    with tempfile.TemporaryDirectory() as empty:
        cold = _first_cycle(empty)
    _first_cycle(None)                                 # the tree's cache written if stale
    warm = _first_cycle(None)
    return {'ekf_first_cycle_fresh_process': {
        'value': warm['total_s'], 'unit': 's', 'baseline': cold['total_s'],
        'ratio': warm['total_s'] / cold['total_s'],
        'what': f"new process: import, model, first predict + GPS + compass update, numba "
                f"cache warm (first cycle {warm['cycle_s']:.2f} s, {warm['cpu_s']:.2f} s CPU "
                f"in all); baseline = empty cache, compiling (first cycle "
                f"{cold['cycle_s']:.2f} s, {cold['cpu_s']:.2f} s CPU in all)"}}


def _offline_hour() -> tuple[float, int]:
    from lvnav_sim.simulation import simulate

    cfg = load_config('sa-on', overrides={'run.duration_s': 3600.0})
    records = records_from_simulation(simulate(cfg), cfg)
    core = FusionCore(cfg)
    t0 = time.perf_counter()
    for r in records:
        core.push(r)
    core.flush()
    return time.perf_counter() - t0, len(records)


def _montecarlo() -> dict[str, dict]:
    """The 100-run sa-off Monte Carlo (batched) and its EKF batched vs looped."""
    from lvnav_fusion.montecarlo import budget_check as mc

    t0 = time.perf_counter()
    res = mc.compare('sa-off', 100)
    total = time.perf_counter() - t0
    passed = sum(c['pass'] for c in res['cells'])
    at, seeds = res['times_s'], range(1, 21)
    t0 = time.perf_counter()
    batched = mc.run_seeds('sa-off', seeds, at, filters=('ekf',))['ekf']
    t1 = time.perf_counter()
    looped = mc.run_seeds('sa-off', seeds, at, filters=('ekf',), batched=False)['ekf']
    t2 = time.perf_counter()
    diff = float(np.max(np.abs(batched - looped)))
    return {
        'montecarlo_sa_off_100': {
            'value': total, 'unit': 's', 'baseline': 20.0, 'ratio': total / 20.0,
            'what': f'lvnav montecarlo --preset sa-off --runs 100 (1500 s, both filters, 1 '
                    f'process, EKF batched; {passed}/{len(res["cells"])} cells pass); '
                    'baseline = the 20 s aim'},
        'montecarlo_ekf_batched_vs_looped': {
            'value': t1 - t0, 'unit': 's', 'baseline': t2 - t1, 'ratio': (t1 - t0) / (t2 - t1),
            'what': f'EKF of 20 sa-off runs x 1500 s (+ their simulation), batched; baseline '
                    f'= one filter after the other (max difference {diff:.1e})'},
    }


def _numpy_reference_us() -> float:
    """Time of one 11x11 triple product (us): how loaded the machine is right now
    (about 1.5 us on an idle core of this machine)."""
    a = np.eye(11)
    n = 20000
    t0 = time.perf_counter()
    for _ in range(n):
        a @ a @ a.T
    return (time.perf_counter() - t0) / n * 1e6


def run() -> dict[str, dict]:
    """The benchmarks (see the module docstring)."""
    ref = _numpy_reference_us()
    (ours, ours_cpu, all_fused, all_fused_cpu, base, jit, jit_cpu), fused = _cycles()
    out = {'ekf_cycles': {'value': ours, 'unit': 'cycles/s', 'baseline': base,
                          'ratio': ours / base,
                          'what': f'predict 0.1 s + gated GPS update ({fused}/20000 fused; '
                                  f'{ours_cpu:,.0f} per CPU s); baseline filterpy EKF with '
                                  'the same matrices (aim 50,000/s)'},
           'ekf_cycles_all_fused': {'value': all_fused, 'unit': 'cycles/s', 'baseline': base,
                                    'ratio': all_fused / base,
                                    'what': 'the same, the fix h(x) + noise: every update '
                                            f'fused ({all_fused_cpu:,.0f} per CPU s); '
                                            'baseline filterpy'},
           'ekf_cycles_jittered': {'value': jit, 'unit': 'cycles/s', 'baseline': ours,
                                   'ratio': jit / ours,
                                   'what': 'the ekf_cycles run with jittered steps, 0.1 s '
                                           '(1 + 0.01 u), u uniform(-1, 1): every step new '
                                           f'(real stamps; {jit_cpu:,.0f} per CPU s); '
                                           'baseline ekf_cycles, fixed 0.1 s'}}
    new_us, seen_us = _new_step_us()
    out['ekf_transition_new_step'] = {
        'value': new_us, 'unit': 'us', 'baseline': seen_us, 'ratio': new_us / seen_us,
        'what': 'rotation bases of a step not seen before (closed forms + gather, one '
                'compiled call; sa-on, 11 states); baseline the step seen before (cached)'}
    out.update(_jit_cost())
    out.update(_montecarlo())
    seconds, n = _offline_hour()
    out['ekf_offline_hour'] = {'value': seconds, 'unit': 's', 'baseline': 3.0,
                               'ratio': seconds / 3.0,
                               'what': f'FusionCore over a simulated 1-hour drive ({n} '
                                       'records); baseline = the 3 s aim'}
    out['ekf_numpy_reference'] = {'value': ref, 'unit': 'us', 'baseline': None,
                                  'ratio': None,
                                  'what': 'one 11x11 triple product now: the machine load '
                                          'behind the numbers above'}
    return out


if __name__ == '__main__':
    for name, row in run().items():
        base = '-' if row['baseline'] is None else f"{row['baseline']:.4g}"
        ratio = '-' if row['ratio'] is None else f"{row['ratio']:.3g}"
        print(f"{name:24s} {row['value']:10.4g} {row['unit']:9s} base {base:>8s} "
              f"ratio {ratio:>6s}  {row['what']}")
