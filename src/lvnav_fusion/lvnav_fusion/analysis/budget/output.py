"""A computed budget shown: the JSON snapshot (the contract), Markdown, CSV and the
plot; ``--scale`` applied to the stored contributions (linear, Section 2.2)."""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Mapping
from dataclasses import replace
from typing import Any

import numpy as np

from lvnav_fusion.analysis.budget.compute import DETERMINISTIC_GROUP, Budget, BudgetError


def _scale_vector(budget: Budget, scale: Mapping[str, float] | None) -> np.ndarray:
    groups = budget.result.groups
    factors = np.ones(len(groups))
    for group, factor in (scale or {}).items():
        if group == DETERMINISTIC_GROUP:
            raise BudgetError(
                f'{DETERMINISTIC_GROUP!r} is not a random source: it is quadratic in the '
                f'nominal trajectory and cannot be scaled linearly'
            )
        if group not in groups:
            raise BudgetError(f'unknown group {group!r}; groups: {", ".join(groups)}')
        if not factor >= 0:
            raise BudgetError(f'scale factor for {group!r} must be >= 0, got {factor}')
        factors[groups.index(group)] = float(factor)
    return factors


def _histories(budget: Budget, scale: Mapping[str, float] | None):
    """Group names, grouped mean squares (K x G x s), total and filter (K x s), display units."""
    res = budget.result
    factors = _scale_vector(budget, scale)
    disp = budget.system.display_factors
    grouped = res.group_contributions() * factors[None, :, None] * disp[None, None, :]
    names = list(res.groups)
    if not res.superposition:
        grouped = np.concatenate([grouped, (res.deterministic * disp)[:, None, :]], axis=1)
        names.append(DETERMINISTIC_GROUP)
    total = grouped.sum(axis=1)
    return names, grouped, total, res.filter_mean_square * disp


def _at_step(budget: Budget, k: int) -> Budget:
    """The budget cut to its step ``k`` (the histories of one step: a snapshot reads no
    other; the same arithmetic, element by element)."""
    res = budget.result
    one = slice(k, k + 1)
    return replace(budget, result=replace(
        res, times=res.times[one], contributions=res.contributions[one],
        total=res.total[one], deterministic=res.deterministic[one],
        filter_mean_square=res.filter_mean_square[one]))


def _notes(budget: Budget, scale: Mapping[str, float] | None) -> list[str]:
    notes = list(budget.system.notes)
    if not budget.result.superposition:
        notes.append(
            'Superposition does not hold for the whole error (Section 2.4: the '
            'linearized-filter terms Xi xbar_r or H_r xbar_r - H_f xbar_f are nonzero). '
            f'The random sources still add (their covariance obeys Eq. 2.27/2.29); '
            f'{DETERMINISTIC_GROUP!r} is the squared mean error they do not include, '
            'quadratic in the nominal trajectory.'
        )
    if scale:
        parts = ', '.join(f'{g} x {f:g}' for g, f in scale.items())
        notes.append(
            f'Scaled from the computed budget without re-running the equations '
            f'(linear in each source, Section 2.2): mean-square of {parts}; the filter '
            "design, and so its own prediction, is unchanged."
        )
    return notes


def snapshot(budget: Budget, at: float | None = None,
             scale: Mapping[str, float] | None = None) -> dict[str, Any]:
    """The JSON budget at time ``at`` (s; default the last step)."""
    try:
        k = budget.result.step_at(at)
    except ValueError as exc:
        raise BudgetError(str(exc)) from None
    names, grouped, total, filt = _histories(_at_step(budget, k), scale)
    states = {}
    for o, state in enumerate(budget.result.output_names):
        ms = float(total[0, o])
        states[state] = {
            'unit': budget.system.units[o],
            'rms': math.sqrt(max(ms, 0.0)),
            'mean_square': ms,
            'filter_mean_square': float(filt[0, o]),
            'contributions': {
                g: {'mean_square': float(grouped[0, i, o]),
                    'fraction': float(grouped[0, i, o] / ms) if ms > 0 else 0.0}
                for i, g in enumerate(names)
            },
        }
    return {
        'time_s': float(budget.result.times[k]),
        'preset': budget.preset,
        'superposition': bool(budget.result.superposition),
        'states': states,
        'notes': _notes(budget, scale),
    }


def _fmt(x: float, scale: float = 0.0) -> str:
    """Four significant figures; round-off residue (below 1e-12 of ``scale``) as 0."""
    if abs(x) <= 1e-12 * abs(scale):
        return '0'
    return f'{x:.4g}'


def to_markdown(snap: Mapping[str, Any]) -> str:
    """A Markdown table per state: each group's mean square and share, then the total."""
    lines = [f"## Error budget: preset `{snap['preset']}` at t = {snap['time_s']:g} s", '']
    for state, entry in snap['states'].items():
        unit = entry['unit']
        lines += [
            f'### {state} ({unit})', '',
            f'| source group | mean square ({unit}^2) | fraction |',
            '| --- | ---: | ---: |',
        ]
        for group, c in entry['contributions'].items():
            frac = 100 * c['fraction'] if abs(c['fraction']) > 1e-12 else 0.0
            lines.append(f"| {group} | {_fmt(c['mean_square'], entry['mean_square'])} | "
                         f"{frac:.1f} % |")
        lines += [
            f"| **total** | **{_fmt(entry['mean_square'])}** | RMS {_fmt(entry['rms'])} {unit} |",
            f"| filter's own prediction | {_fmt(entry['filter_mean_square'])} | "
            f"RMS {_fmt(math.sqrt(max(entry['filter_mean_square'], 0.0)))} {unit} |",
            '',
        ]
    lines.append(f"Superposition: {'holds' if snap['superposition'] else 'does not hold'}.")
    lines += [f'- {n}' for n in snap.get('notes', [])]
    return '\n'.join(lines) + '\n'


def to_csv(budget: Budget, scale: Mapping[str, float] | None = None) -> str:
    """Time histories, one row per step: per state the total, the filter's, each group."""
    names, grouped, total, filt = _histories(budget, scale)
    header = ['time_s']
    for state, unit in zip(budget.result.output_names, budget.system.units, strict=True):
        header += [f'{state}.rms_{unit}', f'{state}.mean_square',
                   f'{state}.filter_mean_square']
        header += [f'{state}.{g}' for g in names]
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator='\n')
    w.writerow(header)
    for k, t in enumerate(budget.result.times):
        row = [f'{t:.6g}']
        for o in range(len(budget.result.output_names)):
            row += [f'{math.sqrt(max(total[k, o], 0.0)):.8g}', f'{total[k, o]:.8g}',
                    f'{filt[k, o]:.8g}']
            row += [f'{grouped[k, i, o]:.8g}' for i in range(len(names))]
        w.writerow(row)
    return buf.getvalue()


def write_plot(budget: Budget, path: str, scale: Mapping[str, float] | None = None,
               t_from: float | None = None) -> None:
    """RMS error against time with each group's RMS contribution (Figures 6.1-6.12)."""
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    names, grouped, total, filt = _histories(budget, scale)
    t = budget.result.times
    sel = t >= (t_from if t_from is not None else t[0])
    outputs = budget.result.output_names
    fig, axes = plt.subplots(len(outputs), 1, figsize=(8, 2.6 * len(outputs)), sharex=True,
                             squeeze=False)
    for o, ax in enumerate(axes[:, 0]):
        ax.plot(t[sel], np.sqrt(np.maximum(total[sel, o], 0)), 'k', lw=2, label='total')
        ax.plot(t[sel], np.sqrt(np.maximum(filt[sel, o], 0)), 'k--', lw=1,
                label="filter's own")
        for i, g in enumerate(names):
            ax.plot(t[sel], np.sqrt(np.maximum(grouped[sel, i, o], 0)), lw=1, label=g)
        ax.set_ylabel(f'{outputs[o]} RMS ({budget.system.units[o]})')
        ax.grid(True, alpha=0.3)
    axes[0, 0].legend(fontsize=7, ncol=2)
    axes[-1, 0].set_xlabel('time (s)')
    axes[0, 0].set_title(f'error budget: {budget.preset}')
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
