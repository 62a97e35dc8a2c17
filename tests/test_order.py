"""The importance order on random trees: a bijection, parents first, every prefix closed."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from skellod_cli.ops.importance import effective
from skellod_cli.ops.order import depths, sort, threshold_exact


@st.composite
def forests(draw, max_size=60):
    """Parents-first forests: parent[i] is -1 or an earlier joint."""
    n = draw(st.integers(1, max_size))
    parents = [-1]
    for i in range(1, n):
        parents.append(draw(st.integers(-1, i - 1)) if draw(st.booleans()) or i < 3 else i - 1)
    importance = draw(st.lists(st.floats(0.01, 100, allow_nan=False), min_size=n, max_size=n))
    return np.array(parents, np.int64), np.array(importance)


@given(forests())
@settings(max_examples=200, deadline=None)
def test_order_is_a_parents_first_bijection(forest):
    parents, importance = forest
    eff = effective(importance, parents)
    order = sort(eff, parents)
    n = len(parents)
    assert sorted(order.new_to_old) == list(range(n))
    assert (order.old_to_new[order.new_to_old] == np.arange(n)).all()
    assert (order.parents < np.arange(n)).all()
    assert (np.diff(order.effective) <= 0).all()
    # every prefix is closed under parents
    for k in range(1, n + 1):
        kept = set(order.new_to_old[:k])
        assert all(parents[j] == -1 or parents[j] in kept for j in kept)


@given(forests())
@settings(max_examples=200, deadline=None)
def test_effective_importance_is_the_subtree_maximum(forest):
    parents, importance = forest
    eff = effective(importance, parents)
    for j in range(len(parents)):
        subtree = {j}
        for i in range(j + 1, len(parents)):
            if parents[i] in subtree:
                subtree.add(i)
        assert eff[j] == max(importance[i] for i in subtree)


@given(forests())
@settings(max_examples=100, deadline=None)
def test_equal_importance_goes_shallower_first_then_by_input_order(forest):
    parents, _ = forest
    order = sort(np.ones(len(parents)), parents)
    depth = depths(parents)
    expected = sorted(range(len(parents)), key=lambda j: (depth[j], j))
    assert list(order.new_to_old) == expected


@given(forests())
@settings(max_examples=100, deadline=None)
def test_threshold_selects_exactly_the_prefix_when_exact(forest):
    parents, importance = forest
    order = sort(effective(importance, parents), parents)
    for k in range(1, len(parents) + 1):
        selected = np.count_nonzero(order.effective >= order.effective[k - 1])
        assert (selected == k) == threshold_exact(order, k)


def test_ties_go_parent_first_then_by_input_position():
    #   0 (1)
    #   ├── 1 (5)      eff 5: ties with 0? no, 0 inherits 5
    #   └── 2 (5)
    parents = np.array([-1, 0, 0])
    order = sort(effective(np.array([1.0, 5.0, 5.0]), parents), parents)
    assert list(order.new_to_old) == [0, 1, 2]
    #   0 (1) ── 1 (1) ── 2 (9)     ;   3 (8) root
    parents = np.array([-1, 0, 1, -1])
    order = sort(effective(np.array([1.0, 1.0, 9.0, 8.0]), parents), parents)
    assert list(order.new_to_old) == [0, 1, 2, 3]
    assert list(order.effective) == [9, 9, 9, 8]
