"""The flat-array helpers every joint remap relies on, against brute force on random forests."""

from __future__ import annotations

import glb
import numpy as np
from conftest import sample
from hypothesis import given, settings
from hypothesis import strategies as st
from test_order import forests

from skellod_cli.errors import did_you_mean
from skellod_cli.skeleton import depths, inverse_permutation, over_subtrees, permuted_parents


def _ancestors(parents, j):
    while parents[j] != -1:
        j = parents[j]
        yield j


@given(forests())
@settings(max_examples=100, deadline=None)
def test_over_subtrees_combines_each_joint_with_every_descendant(forest):
    parents, values = forest
    totals = over_subtrees(values, parents, np.add)
    highest = over_subtrees(values, parents, max)
    expected = values.copy()
    for j in range(len(parents)):
        for a in _ancestors(parents, j):
            expected[a] += values[j]
    assert np.allclose(totals, expected)
    for j in range(len(parents)):
        below = [i for i in range(len(parents)) if i == j or j in set(_ancestors(parents, i))]
        assert highest[j] == values[below].max()
    assert np.array_equal(values, forest[1])  # the input is not modified


@given(forests())
@settings(max_examples=100, deadline=None)
def test_depths_count_the_ancestors(forest):
    parents = forest[0]
    assert [len(list(_ancestors(parents, j))) for j in range(len(parents))] == \
        depths(parents).tolist()


@given(st.permutations(range(12)), st.integers(0, 12))
def test_inverse_permutation_undoes_the_permutation_and_marks_what_it_leaves_out(perm, k):
    new_to_old = np.array(perm, np.int64)
    old_to_new = inverse_permutation(new_to_old)
    assert np.array_equal(old_to_new[new_to_old], np.arange(12))
    part = inverse_permutation(new_to_old[:k], 12)
    assert np.array_equal(part[new_to_old[:k]], np.arange(k))
    assert (part[new_to_old[k:]] == -1).all()


@given(forests(), st.randoms(use_true_random=False))
@settings(max_examples=100, deadline=None)
def test_permuted_parents_names_the_same_parent_joint(forest, rnd):
    parents = forest[0]
    n = len(parents)
    # a random parents-first order: repeatedly take any joint whose parent is placed
    placed, new_to_old = set(), []
    while len(new_to_old) < n:
        ready = [j for j in range(n) if j not in placed and (parents[j] == -1 or parents[j] in placed)]
        j = rnd.choice(ready)
        placed.add(j)
        new_to_old.append(j)
    new_to_old = np.array(new_to_old, np.int64)
    new_parents = permuted_parents(parents, new_to_old, inverse_permutation(new_to_old))
    assert (new_parents < np.arange(n)).all()
    for pos, j in enumerate(new_to_old):
        p = new_parents[pos]
        assert (p == -1) == (parents[j] == -1)
        assert p == -1 or new_to_old[p] == parents[j]


def test_did_you_mean_names_the_closest_choices_or_nothing():
    assert did_you_mean("lod", ["lods", "importance"]) == "; did you mean 'lods'?"
    assert did_you_mean("Haed", ["Head", "Hand", "Head"], n=3, cutoff=0.5) == \
        "; did you mean 'Head', 'Hand'?"
    assert did_you_mean("xyz", ["lods", "importance"]) == ""
    # a name with a line break stays on the error's one line
    assert "\n" not in did_you_mean("Arm", ["Arm\nL"], cutoff=0.1)


def test_glb_helper_round_trips_a_sample():
    data = sample("Fox.glb").read_bytes()
    gltf, binary = glb.unpack(data)
    again = glb.unpack(glb.pack(b'{"asset": {"version": "2.0"}}', binary))
    assert gltf["asset"]["version"] == "2.0" and again[1] == binary
    assert len(glb.pack(b"{}", b"\1")) % 4 == 0
