"""The matcher's matches on the real Denver traces equal the stored ones (``stored_matches``:
what they are, where they come from, how to refresh them after a deliberate change)."""

from __future__ import annotations

import math

import pytest

from .stored_matches import COLUMNS, match_rows, read_stored

EXACT = ('track', 'fix', 'status', 'locked', 'segment', 'way_id', 'n_candidates')
CLOSE = {'x_m': 1e-6, 'y_m': 1e-6, 'confidence': 1e-9, 'best_cost': 1e-9}  # absolute


def test_the_matches_on_the_real_denver_traces_are_the_stored_ones():
    got, stored = match_rows(), read_stored()
    assert len(got) == len(stored)
    assert {r['status'] for r in stored} >= {'locked', 'acquiring', 'off_road', 'no_road'}
    for g, s in zip(got, stored, strict=True):
        where = f'{s["track"]} fix {s["fix"]}'
        assert {c: g[c] for c in EXACT} == {c: s[c] for c in EXACT}, where
        for c, tol in CLOSE.items():
            if s[c] == '' or g[c] == '':
                assert g[c] == s[c], f'{where}: {c}'
            elif not (math.isnan(float(s[c])) and math.isnan(float(g[c]))):
                assert float(g[c]) == pytest.approx(float(s[c]), abs=tol), f'{where}: {c}'
    assert set(COLUMNS) == set(stored[0])
