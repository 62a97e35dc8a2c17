"""Influence folding and hygiene on random weights."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from skellod_cli.ops.reduce import FLOAT_UNITS, clean, fold_targets, stored_weights


@st.composite
def influence_sets(draw):
    v = draw(st.integers(1, 40))
    m = draw(st.sampled_from([4, 8]))
    joints = draw(hnp.arrays(np.int64, (v, m), elements=st.integers(0, 9)))
    weights = draw(hnp.arrays(np.float64, (v, m), elements=st.floats(0, 1, allow_nan=False)))
    k = draw(st.integers(1, 8))
    units = draw(st.sampled_from([255, 65535, FLOAT_UNITS]))
    return joints, weights, k, units


@given(influence_sets())
@settings(max_examples=300, deadline=None)
def test_clean_sums_exactly_and_respects_max_influences(case):
    joints, weights, k, units = case
    out = clean(joints, weights, k, units)
    assert (out.weights.sum(axis=1) == units).all()
    assert (np.count_nonzero(out.weights, axis=1) <= k).all()
    assert out.joints.shape[1] % 4 == 0
    assert (np.diff(out.weights, axis=1) <= 0).all()
    assert (out.joints[out.weights == 0] == 0).all()
    for row_j, row_w in zip(out.joints, out.weights):
        live = row_j[row_w > 0]
        assert len(live) == len(set(live)), "a joint appears twice"
    ctype = {255: 5121, 65535: 5123, FLOAT_UNITS: 5126}[units]
    stored = stored_weights(out, ctype)
    if ctype == 5126:
        assert (stored.sum(axis=1, dtype=np.float32) == 1.0).all()


@given(influence_sets())
@settings(max_examples=200, deadline=None)
def test_clean_keeps_the_strongest_merged_influences(case):
    joints, weights, k, units = case
    out = clean(joints, weights, k, units)
    for row_j, row_w, q_j, q_w in zip(joints, weights, out.joints, out.weights):
        merged = {}
        for j, w in zip(row_j, row_w):
            merged[j] = merged.get(j, 0.0) + w
        total = sum(merged.values())
        if total <= 0:
            assert q_w[0] == units and q_j[0] == 0
            continue
        kept = {j for j, w in zip(q_j, q_w) if w > 0}
        assert kept <= set(merged)
        dropped = set(merged) - kept
        if kept and dropped:
            weakest_kept = min(merged[j] for j in kept)
            strongest_dropped = max(merged[j] for j in dropped)
            # quantization can zero a tiny weight, never keep a weaker one over a stronger one
            assert strongest_dropped <= weakest_kept + total / units * len(merged)


def test_fold_targets_go_to_the_nearest_kept_ancestor():
    #   0 ── 1 ── 2 ── 3
    #         └── 4
    parents = np.array([-1, 0, 1, 2, 1])
    kept = np.array([True, True, False, False, False])
    assert list(fold_targets(kept, parents)) == [0, 1, 1, 1, 1]
    kept = np.array([True, False, True, False, False])
    assert list(fold_targets(kept, parents)) == [0, 0, 2, 2, 0]
