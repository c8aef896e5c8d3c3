"""Simulator throughput: one simulated hour of every sensor written into a bag, as x real time.

All sensors on (gyro 10 Hz -> volts + Imu, odometer 10 Hz, GPS 2 Hz, compass 2 Hz, GPS
heading 2 Hz), truth fix + odometry 10 Hz, true sensor errors 1 Hz: about 205k messages,
through ``lvnav_sim.sim_cli.simulate_to_bag`` (the code ``lvnav simulate`` runs), on the
thesis's straight road and on route following over the West Oakland map. Imports are done
before timing (they cost ~2.5 s once per process: scipy.stats via filterpy).

Baseline: the issue's aim, 500x real time. Also reported: the simulation alone (no
encoding, no bag), to show where the time goes.

    python bench/bench_sim.py      (or make bench)
"""

from __future__ import annotations

import shutil
import tempfile
import time
from pathlib import Path

from lvnav_sim.config import load_config
from lvnav_sim.sim_cli import simulate_to_bag
from lvnav_sim.simulation import Simulator

HOUR_S = 3600.0
AIM = 500.0
ALL_SENSORS = {'run.duration_s': HOUR_S, 'compass.enabled': True, 'gps_heading.enabled': True}


def _to_bag(cfg) -> tuple[float, int]:
    tmp = Path(tempfile.mkdtemp(prefix='lvnav-bench-sim-'))
    try:
        start = time.perf_counter()
        counts = simulate_to_bag(cfg, tmp / 'bag')
        return time.perf_counter() - start, sum(counts.values())
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def _sim_only(cfg) -> float:
    start = time.perf_counter()
    sim = Simulator(cfg)
    for _ in sim.chunks(120.0):
        pass
    return time.perf_counter() - start


def run() -> dict[str, dict]:
    straight = load_config(preset='sa-on', overrides=ALL_SENSORS)
    _to_bag(straight.replace(**{'run.duration_s': 10.0}))  # warm up imports and caches
    out = {}
    wall, n = _to_bag(straight)
    out['sim_hour_to_bag_straight'] = {
        'value': HOUR_S / wall, 'unit': 'x real time', 'baseline': AIM,
        'ratio': HOUR_S / wall / AIM,
        'what': f'1 h of all sensors + truth ({n} msgs) into an MCAP bag, straight road'}
    wall = _sim_only(straight)
    out['sim_hour_core_only'] = {
        'value': HOUR_S / wall, 'unit': 'x real time', 'baseline': None, 'ratio': None,
        'what': '1 h of all sensors + truth simulated (columnar arrays, no encoding or bag)'}
    route = load_config(preset='default', overrides=ALL_SENSORS)  # West Oakland roads
    wall, n = _to_bag(route)
    out['sim_hour_to_bag_route'] = {
        'value': HOUR_S / wall, 'unit': 'x real time', 'baseline': AIM,
        'ratio': HOUR_S / wall / AIM,
        'what': f'1 h route following on West Oakland ({n} msgs) into an MCAP bag'}
    return out


if __name__ == '__main__':
    for name, row in run().items():
        print(f'{name:28s} {row["value"]:10.1f} {row["unit"]:12s} {row["what"]}')
