"""The compiled discretization (issue 15: a new step, i.e. every step on jittered stamps).

``estimator/discretize.py`` defines the closed forms once, as numba kernels; the 50-digit
Van Loan tests (``test_discretize_closed_form.py``) run through them. Here: the same
definitions run by the Python interpreter (``NUMBA_DISABLE_JIT=1``, in a child process)
give the same numbers as compiled (the compiler neither contracts nor reorders the
arithmetic), a process kind without a closed form still goes by its own Van Loan, and
``make build``'s warm-up compiles every signature a filter's first new step calls.
"""

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from lvnav_fusion.estimator.filter_model import FilterModel
from lvnav_fusion.estimator.transition_basis import CACHE_SIZE, TransitionBasis
from lvnav_sim.config import load_config
from lvnav_sim.processes import ErrorProcess, RandomWalk

_PRESETS = [('sa-on', {}), ('sa-off', {}), ('dgps', {'compass.enabled': True}),
            ('dgps-odometer-1cm', {'filter.odometer_quantization_model': 'phase'}),
            ('gps-heading', {}), ('modern-rtk', {})]

_BASES = """
import sys
import numpy as np
from lvnav_fusion.estimator.filter_model import FilterModel
from lvnav_sim.config import load_config
presets, path = eval(sys.argv[1]), sys.argv[2]
dts = np.exp(np.random.default_rng(4).uniform(np.log(1e-4), np.log(2.0), 150))
out = {}
for p, (name, overrides) in enumerate(presets):
    model = FilterModel.from_config(load_config(name, overrides=overrides))
    for i, dt in enumerate(dts):
        for k, a in enumerate(model._rotation_basis(float(dt))):
            out[f'{p} {i} {k}'] = a
np.savez(path, dts=dts, **out)
"""


def _child(script: str, *args: str, **env: str) -> str:
    proc = subprocess.run([sys.executable, '-c', script, *args], env=dict(os.environ, **env),
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    return proc.stdout


def test_compiled_new_steps_equal_the_same_closed_forms_interpreted(tmp_path):
    """150 random steps in [1e-4, 2] s (every range of the series and the written form)
    on six presets: the bases of the compiled kernels against the same kernels run by
    the interpreter, bit for bit."""
    path = tmp_path / 'interpreted.npz'
    _child(_BASES, repr(_PRESETS), str(path), NUMBA_DISABLE_JIT='1')
    ref = np.load(path)
    for p, (name, overrides) in enumerate(_PRESETS):
        model = FilterModel.from_config(load_config(name, overrides=overrides))
        for i, dt in enumerate(ref['dts']):
            for k, got in enumerate(model._rotation_basis(float(dt))):
                want = ref[f'{p} {i} {k}']
                assert np.array_equal(got, want), (
                    f'{name}, dt {dt:.6g}, basis {k}: max relative difference '
                    f'{np.max(np.abs(got - want) / np.maximum(np.abs(want), 1e-300)):.2e}')


def test_bases_a_caller_holds_are_not_written_over_by_new_steps():
    """A new step writes into the oldest step's arrays only when nothing else holds them:
    a whole triple, one array of it, or a view of one kept across many new steps stays."""
    model = FilterModel.from_config(load_config('sa-on'))
    triple = model._rotation_basis(0.5)
    q_b = model._rotation_basis(0.6)[1]
    row = model._rotation_basis(0.7)[1][0]
    want = ([a.copy() for a in triple], q_b.copy(), row.copy())
    for dt in 0.1 + 1e-4 * np.arange(5 * CACHE_SIZE):
        model._rotation_basis(float(dt))
    assert all(np.array_equal(a, b) for a, b in zip(triple, want[0], strict=True))
    assert np.array_equal(q_b, want[1]) and np.array_equal(row, want[2])
    fresh = FilterModel.from_config(load_config('sa-on'))
    assert np.array_equal(q_b, fresh._rotation_basis(0.6)[1])


class _Damped(ErrorProcess):
    """A process kind the closed forms do not know (a damped oscillator, two states)."""

    def __init__(self) -> None:
        self._set([[0.0, 1.0], [-4.0, -0.3]], [[0.0], [0.2]], [[1.0, 0.0]], np.eye(2))


def test_a_kind_without_a_closed_form_goes_by_its_own_van_loan():
    blocks = ((slice(6, 8), _Damped()), (slice(8, 9), RandomWalk(psd=2e-6)))
    basis = TransitionBasis(9, 3.0, 1.0, 1e-5, 1e-6, blocks)
    for dt in (0.013, 0.1, 1.7):
        M, b = basis.local(dt)
        Phi, Q = blocks[0][1].discretize(dt)
        assert np.array_equal(M[0][6:8, 6:8], Phi) and np.array_equal(M[2][6:8, 6:8], Q)
        assert M[0][8, 8] == 1.0 and M[2][8, 8] == 2e-6 * dt
        for got, want in zip(basis.rotated(dt), basis.rotate(M, b), strict=True):
            assert np.array_equal(got, want)


_FIRST_STEPS = """
import json, sys
import numpy as np
from lvnav_fusion.estimator import discretize
from lvnav_fusion.estimator.filter_model import FilterModel
from lvnav_sim.config import load_config
if sys.argv[1] == 'warm':                     # only the warm-up in this process
    discretize.warm()
    sys.exit()
model = FilterModel.from_config(load_config('dgps-odometer-1cm'))
x = np.zeros(model.n)
x[2] = 10.0
for dt in (0.1, 0.0993, 1e-3):
    model.transition(x, 1e-3, dt)
kernels = ('rotated_bases', 'step_values', 'scatter', 'leaf_values', 'kinematic_values')
json.dump({'misses': {k: sum(getattr(discretize, k).stats.cache_misses.values())
                      for k in kernels},
           'loaded': sum(discretize.rotated_bases.stats.cache_hits.values())}, sys.stdout)
"""


@pytest.mark.slow
def test_the_warm_up_compiles_what_a_new_process_first_steps_call(tmp_path):
    """``discretize.warm`` (``make build``, through ``ekf_kernels.warm``) into an empty
    cache; then a new process's first transitions load every kernel, none compiles."""
    cache = {'NUMBA_CACHE_DIR': str(tmp_path / 'numba')}
    assert _child(_FIRST_STEPS, 'warm', **cache) == ''
    got = json.loads(_child(_FIRST_STEPS, 'load', **cache))
    assert not any(got['misses'].values()), got
    assert got['loaded'] == 1
