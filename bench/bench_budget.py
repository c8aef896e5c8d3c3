"""Error budgets: all sources of the three baseline presets over 1500 s at 0.5 s.

``lvnav_fusion.analysis.sensitivity.run`` runs the filter once for all sources, then
propagates every source (P0 sources as factors riding with the total, the others as a
batch of small blocks) and the total; the filter pass and the time loop are compiled
numba kernels, one call each for all the steps (docs/budget.md, "Where the time goes").
The first run in the process (``budget_first_run_3_presets``) also loads the kernels from
numba's disk cache (or compiles them, ~15 s CPU, on a clone where ``kernels.warm()`` has
not run); the ``batched`` rows are the best of 3 after it. The baseline is the thesis's
procedure, one source at a time with the literal recursion (``run_naive``: Eq. 2.27-2.30
in full, the filter re-run for each source), measured in the same process on the same
problems. Building the problems (linearizing the filter, discretizing the reference) is
timed separately (best of 3, after a first build that fills the per-process caches) against
building every step afresh; ``budget_build_plus_batched_3_presets`` is what a user waits
for past start-up (imports and the schema, ``budget_startup``), against the 0.3 s aim.

The measurement runs in a child process with ``OPENBLAS_NUM_THREADS=1``: the matrices
are 30 x 30 at most, where BLAS threads only add synchronisation (on a shared 2-core
machine they made both numbers 2-3x slower). Wall-clock and CPU seconds are reported.

    python bench/bench_budget.py      (or make bench)
"""

from __future__ import annotations

import json
import os
import subprocess
import sys

PRESETS = ('sa-on', 'sa-off', 'dgps')

#: issue 15's aim for the three budgets, building and propagating, in seconds
AIM_S = 0.3

_CHILD = r'''
import json, time
t0, c0 = time.perf_counter(), time.process_time()
import filterpy.common  # Van Loan, imported on the first discretization (scipy.stats)
from lvnav_fusion.analysis.budget import build_system
from lvnav_fusion.analysis.reference_system import land_vehicle_problem
from lvnav_fusion.analysis.sensitivity import run, run_naive
from lvnav_sim.config import load_config, schema
schema()
start = (time.perf_counter() - t0, time.process_time() - c0)

presets = %r
def timed(fn, repeat):
    best = (float('inf'), float('inf'))
    for _ in range(repeat):
        w, c = time.perf_counter(), time.process_time()
        fn()
        best = min(best, (time.perf_counter() - w, time.process_time() - c))
    return best

t0, c0 = time.perf_counter(), time.process_time()
problems = [build_system(p).problem for p in presets]
first = (time.perf_counter() - t0, time.process_time() - c0)   # + per-process caches
first_run = timed(lambda: [run(p) for p in problems], 1)     # + loading the kernels
build = timed(lambda: [build_system(p) for p in presets], 3)
configs = [load_config(preset=p) for p in presets]
per_step = timed(lambda: [land_vehicle_problem(c, distinct_steps=False) for c in configs], 1)
batched = timed(lambda: [run(p) for p in problems], 3)
naive = timed(lambda: [run_naive(p) for p in problems], 1)
print(json.dumps({'start': start, 'first': first, 'first_run': first_run, 'build': build,
                  'per_step': per_step,
                  'batched': batched, 'naive': naive,
                  'sources': sum(len(p.sources) for p in problems),
                  'distinct': [len({id(s) for s in p.steps}) for p in problems],
                  'steps': len(problems[0].steps)}))
'''


def _row(value, unit, what, baseline=None, ratio=None) -> dict:
    return {'value': value, 'unit': unit, 'baseline': baseline, 'ratio': ratio, 'what': what}


def run() -> dict[str, dict]:
    """The benchmark entry point for bench/run.py."""
    env = dict(os.environ, OPENBLAS_NUM_THREADS='1', OMP_NUM_THREADS='1',
               MKL_NUM_THREADS='1')
    out = subprocess.run([sys.executable, '-c', _CHILD % (PRESETS,)], env=env,
                         capture_output=True, text=True, check=True)
    r = json.loads(out.stdout.strip().splitlines()[-1])
    (bw, bc), (nw, nc) = r['batched'], r['naive']
    (dw, dc), (sw, sc), (fw, fc) = r['build'], r['per_step'], r['first']
    what = (f'sa-on + sa-off + dgps: {r["sources"]} sources, {r["steps"]} steps each; '
            'batched (best of 3) vs one source at a time, literal recursion')
    return {
        'budget_batched_3_presets': _row(bw, 's', what, nw, nw / bw),
        'budget_batched_3_presets_cpu': _row(
            bc, 's cpu', 'the same, process CPU time (less sensitive to other load)', nc,
            nc / bc),
        'budget_build_3_presets': _row(
            dw, 's', f'building the three problems (filter linearization, reference '
            f'discretization), best of 3, {dc:.3g} s cpu; {"/".join(map(str, r["distinct"]))} '
            f'distinct steps; baseline: every step built afresh (distinct_steps=False)',
            sw, sw / dw),
        'budget_build_3_presets_cpu': _row(dc, 's cpu', 'the same, CPU', sc, sc / dc),
        'budget_first_run_3_presets': _row(
            r['first_run'][0], 's', f'the first propagation in a process '
            f'({r["first_run"][1]:.3g} s cpu): also loads the compiled kernels from the disk '
            'cache (not in the rows above)'),
        'budget_build_first_3_presets': _row(
            fw, 's', f'the first build in a process ({fc:.3g} s cpu): also fills the '
            'per-process caches (Van Loan discretizations, kinematic expm)'),
        'budget_startup': _row(
            r['start'][0], 's', f'imports and the configuration schema, once per process '
            f'({r["start"][1]:.3g} s cpu; not in the rows above)'),
        'budget_build_plus_batched_3_presets': _row(
            dw + bw, 's', f'build + propagation, what three lvnav budget runs cost past '
            f'start-up (cpu {dc + bc:.3g} s); baseline: the aim, ratio = aim / value', AIM_S,
            AIM_S / (dw + bw)),
    }


if __name__ == '__main__':
    for name, row in run().items():
        print(name, row)
