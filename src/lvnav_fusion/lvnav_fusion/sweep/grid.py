"""The grid of a sweep: its points (the product of the axes), their identity and cost."""

from __future__ import annotations

import hashlib
import json
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from itertools import product
from typing import Any

from lvnav_fusion.sweep.spec import SweepSpec, _value_text

__all__ = ['Point', 'PointTask', 'grid', 'point_cost', 'tasks_for']



@dataclass(frozen=True)
class Point:
    """One point of the grid: its axis values and the full overrides given to the budget."""

    index: int
    coords: dict[str, Any]
    overrides: dict[str, Any]
    id: str


@dataclass(frozen=True)
class PointTask:
    """What a worker needs to evaluate one point (plain, picklable data)."""

    point: Point
    preset: str
    at: tuple[float | None, ...] | None
    budget: bool
    monte_carlo_runs: int
    monte_carlo_seed: int
    top_groups: int


def _identity(spec: SweepSpec, override_texts: Any) -> dict[str, Any]:
    """What a point computes, besides its overrides' texts."""
    return {'preset': spec.preset, 'overrides': override_texts,
            'at': list(spec.at) if spec.at is not None else None, 'budget': spec.budget,
            'monte_carlo': [spec.monte_carlo_runs, spec.monte_carlo_seed]}


class _PointIds:
    """A stable identity of what a point computes, which resume matches rows by: the
    first 16 hex digits of the sha1 of ``json.dumps(identity, sort_keys=True)``, the
    overrides as ``{key: _value_text(value)}``. The JSON is made in pieces: the text
    around the overrides once, each ``"key": "value text"`` once per value object of the
    sweep (one encoding per point was 27 us, the most of :func:`grid` for 1000 points)."""

    _MARK = '\x00overrides\x00'

    def __init__(self, spec: SweepSpec) -> None:
        self.head, self.tail = json.dumps(_identity(spec, self._MARK), sort_keys=True).split(
            json.dumps(self._MARK))
        self.pieces: dict[tuple[str, int], str] = {}
        self.kept: list[Any] = []          # the values keyed by id() stay alive

    def __call__(self, overrides: Mapping[str, Any]) -> str:
        parts = []
        for key in sorted(overrides):
            value = overrides[key]
            piece = self.pieces.get((key, id(value)))
            if piece is None:
                piece = f'{json.dumps(key)}: {json.dumps(_value_text(value))}'
                self.pieces[key, id(value)] = piece
                self.kept.append(value)
            parts.append(piece)
        blob = f'{self.head}{{{", ".join(parts)}}}{self.tail}'.encode()
        return hashlib.sha1(blob, usedforsecurity=False).hexdigest()[:16]


def grid(spec: SweepSpec) -> list[Point]:
    """The points of the sweep: the product of the axes (first axis slowest)."""
    points = []
    point_id = _PointIds(spec)
    for index, combo in enumerate(product(*(axis.values for axis in spec.axes))):
        coords: dict[str, Any] = {}
        for axis, values in zip(spec.axes, combo, strict=True):
            coords.update(zip(axis.keys, values, strict=True))
        overrides = {**spec.fixed, **coords}
        points.append(Point(index=index, coords=coords, overrides=overrides,
                            id=point_id(overrides)))
    return points


def point_cost(spec: SweepSpec, coords: Mapping[str, Any]) -> float | None:
    """The sensor cost of a point: ``costs.base`` plus the price of each costed value."""
    if spec.costs is None:
        return None
    total = float(spec.costs.get('base', 0.0))
    for key, table in spec.costs.items():
        if key != 'base':
            total += table[_value_text(coords[key])]
    return total


def tasks_for(spec: SweepSpec, points: Iterable[Point],
              monte_carlo_runs: int | None = None) -> list[PointTask]:
    """One :class:`PointTask` per point (``monte_carlo_runs``: instead of the sweep's, 0
    for budget tasks when the runs go in tasks of their own)."""
    runs = spec.monte_carlo_runs if monte_carlo_runs is None else monte_carlo_runs
    return [PointTask(point=p, preset=spec.preset, at=spec.at, budget=spec.budget,
                      monte_carlo_runs=runs,
                      monte_carlo_seed=spec.monte_carlo_seed, top_groups=spec.top_groups)
            for p in points]
