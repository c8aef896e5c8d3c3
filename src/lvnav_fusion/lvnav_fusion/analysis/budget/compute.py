"""Budgets of presets: a preset -> its analysis system -> the batched sensitivity
analysis (:func:`lvnav_fusion.analysis.sensitivity.run`), groups in report order."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from functools import lru_cache
from importlib import resources
from typing import Any

import numpy as np
import yaml

from lvnav_fusion.analysis.sensitivity import (
    AnalysisSystem,
    BudgetResult,
    ErrorSource,
    SensitivityProblem,
    Step,
    run,
)
from lvnav_fusion.errors import LvnavFusionError

#: Group name of the squared mean error when superposition does not hold (Section 2.4).
DETERMINISTIC_GROUP = 'nominal trajectory (deterministic)'

#: Report order of the groups (the thesis's rows first); others follow in source order.
GROUP_ORDER = (
    'P0', 'Q', 'R',
    'GPS bias drift', 'GPS measurement noise', 'rate gyro bias drift',
    'rate gyro measurement noise', 'odometer bias drift', 'odometer quantization noise',
    'compass bias', 'compass magnetic disturbance', 'compass measurement noise',
    'GPS heading bias', 'GPS heading measurement noise', 'map-matching',
)

_GM_KEYS = ('tau_r', 'tau_f', 'q_r', 'q_f', 'r_r', 'r_f', 'T', 'duration_s')


class BudgetError(LvnavFusionError):
    """A budget request that cannot be served (unknown preset, group, key, time)."""


@dataclass
class Budget:
    """A computed budget: the system analysed and its time histories."""

    preset: str
    system: AnalysisSystem
    result: BudgetResult
    bag_problems: tuple[str, ...] = ()  # what a recovered damaged bag lost (compute_bag)


def _fusion_presets() -> dict[str, Any]:
    folder = resources.files('lvnav_fusion').joinpath('config', 'presets')
    out = {}
    if folder.is_dir():
        for p in folder.iterdir():
            if p.name.endswith('.yaml'):
                out[p.name[:-5]] = p
    return out


@lru_cache(maxsize=16)
def _fusion_preset_tree(preset: str) -> dict[str, Any]:
    """A budget preset's YAML tree, parsed once a process (read, never changed, by
    :func:`build_system`): ~1.2 ms a parse, half of a gm-example sweep point's cost."""
    return yaml.safe_load(_fusion_presets()[preset].read_text(encoding='utf-8')) or {}


def list_budget_presets() -> list[str]:
    """Every preset ``lvnav budget`` accepts."""
    from lvnav_sim.config import list_presets

    return sorted(set(_fusion_presets()) | set(list_presets()))


def gm_example_system(tau_r: float = 1.0, tau_f: float = 1.0, q_r: float = 1.0,
                      q_f: float = 1.0, r_r: float = 1.0, r_f: float = 1.0, T: float = 1.0,
                      duration_s: float = 100.0) -> AnalysisSystem:
    """The Section 2.3 example (Eq. 2.31-2.41) as a sensitivity problem.

    ``Phi = exp(-T / tau)`` (Eq. 2.38); the discrete process noise is
    ``q tau / 2 (1 - exp(-2 T / tau))`` (Eq. 2.39); ``P_c,0^- = diag(q_r tau_r / 2, 0)``
    (Eq. 2.41). ``r_r`` and ``r_f`` are taken as the variance of one measurement's
    noise (the thesis calls them spectral densities; with ``T = 1`` s the two readings
    coincide). The filter starts from its own stationary variance ``q_f tau_f / 2``.
    Three sources: ``P0``, ``Q``, ``R`` (the groups of Tables 2.1-2.2).
    """
    for name, value in (('tau_r', tau_r), ('tau_f', tau_f), ('T', T),
                        ('duration_s', duration_s)):
        if not value > 0:
            raise BudgetError(f'gm-example: {name} must be > 0, got {value}')
    for name, value in (('q_r', q_r), ('q_f', q_f), ('r_r', r_r), ('r_f', r_f)):
        if not value >= 0:
            raise BudgetError(f'gm-example: {name} must be >= 0, got {value}')
    one = np.ones((1, 1))
    qd_r = q_r * tau_r / 2 * (1 - math.exp(-2 * T / tau_r))
    qd_f = q_f * tau_f / 2 * (1 - math.exp(-2 * T / tau_f))
    step = Step(
        Phi_r=math.exp(-T / tau_r) * one, Q_r=qd_r * one[None], H_r=one,
        R_r=r_r * one[None], C_r=one, Phi_f=math.exp(-T / tau_f) * one, Q_f=qd_f * one,
        H_f=one, R_f=r_f * one, C_f=one, B=np.zeros((1, 1)), Gamma=np.zeros((1, 1)),
        Psi=np.zeros((0, 1, 1)),
    )
    k = round(duration_s / T) + 1
    problem = SensitivityProblem(
        sources=[ErrorSource('P_r(0)', 'P0', 'P0'), ErrorSource('Q_r', 'Q', 'Q'),
                 ErrorSource('R_r', 'R', 'R')],
        P_r0=(q_r * tau_r / 2) * one[None], P_f0=(q_f * tau_f / 2) * one,
        steps=[step] * k, times=np.arange(k) * T, output_names=['x'],
    )
    return AnalysisSystem(
        problem=problem, units=['1'], display_factors=np.ones(1),
        notes=['gm-example: r_r, r_f taken as the variance of one measurement (Eq. 2.36-2.37).'],
        description='Section 2.3: first-order Gauss-Markov state measured in white noise',
    )


def _number(key: str, value: Any) -> float:
    try:
        return float(value)
    except (TypeError, ValueError):
        raise BudgetError(f'{key}: {value!r} is not a number') from None


def build_system(preset: str, overrides: Mapping[str, Any] | None = None) -> AnalysisSystem:
    """The analysis system a preset (plus ``--set`` overrides) describes."""
    overrides = dict(overrides or {})
    fusion = _fusion_presets()
    if preset in fusion:
        tree = _fusion_preset_tree(preset)
        if tree.get('system') != 'gm-example':
            raise BudgetError(f'preset {preset!r}: unknown system {tree.get("system")!r}')
        params = {k: _number(k, v) for k, v in (tree.get('parameters') or {}).items()}
        for key, value in overrides.items():
            if key not in _GM_KEYS:
                raise BudgetError(
                    f'gm-example has no key {key!r}; keys: {", ".join(_GM_KEYS)}'
                )
            params[key] = _number(key, value)
        system = gm_example_system(**params)
        system.description = tree.get('description', system.description)
        return system
    from lvnav_sim.config import ConfigError, list_presets

    if preset not in list_presets():
        raise BudgetError(
            f'unknown preset {preset!r}; available: {", ".join(list_budget_presets())}'
        )
    from lvnav_fusion.analysis.reference_system import ReferenceSystemError, land_vehicle_system

    try:
        return land_vehicle_system(preset, overrides)
    except (ConfigError, ReferenceSystemError) as exc:
        raise BudgetError(str(exc)) from None


def _ordered(result: BudgetResult) -> BudgetResult:
    rank = {g: i for i, g in enumerate(GROUP_ORDER)}
    result.groups = sorted(result.groups, key=lambda g: (rank.get(g, len(rank)),
                                                          result.groups.index(g)))
    return result


def compute(preset: str, overrides: Mapping[str, Any] | None = None, *,
            analyse: Any = None) -> Budget:
    """Build the system of a preset and run the batched sensitivity analysis.

    ``analyse`` (problem -> :class:`BudgetResult`, default :func:`run`): the sweep's
    reuse between points (``lvnav_fusion.sweep.reuse``) passes its own."""
    system = build_system(preset, overrides)
    result = (analyse or run)(system.problem)
    return Budget(preset=preset, system=system, result=_ordered(result))
