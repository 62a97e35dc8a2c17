"""The importance order: parents first, most important first, so every prefix is a sub-skeleton."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from skellod_cli.skeleton import depths, inverse_permutation, permuted_parents


@dataclass(frozen=True)
class Order:
    """A permutation of the joints.

    new_to_old  (J,) int64  input joint at each new position
    old_to_new  (J,) int64  new position of each input joint: the one remap applied everywhere
    parents     (J,) int64  parent of each new position, parents[i] < i
    effective   (J,) float64 effective importance in the new order, non-increasing
    partner     (J,) int64  new position of each position's mirror partner, -1 without one
    """

    new_to_old: np.ndarray
    old_to_new: np.ndarray
    parents: np.ndarray
    effective: np.ndarray
    partner: np.ndarray | None = None


def sort(effective: np.ndarray, parents: np.ndarray, pairs: np.ndarray | None = None) -> Order:
    """Joints by effective importance, descending; ties shallower first, then mirror pairs side
    by side (left before right), then by input position.

    effective (J,) float64, parents (J,) int64 parents-first, pairs (P, 2) int64 (left, right)
    mirror pairs. A child never has more effective importance than its parent and is deeper,
    so sorting by these keys alone puts every parent first; a pair sorts at its first side's
    input position.
    """
    n = len(parents)
    effective = np.asarray(effective, np.float64)
    pairs = np.zeros((0, 2), np.int64) if pairs is None else np.asarray(pairs, np.int64).reshape(-1, 2)
    group = np.arange(n, dtype=np.int64)
    side = np.zeros(n, np.int64)
    group[pairs[:, 0]] = group[pairs[:, 1]] = np.minimum(pairs[:, 0], pairs[:, 1])
    side[pairs[:, 1]] = 1
    new_to_old = np.lexsort((np.arange(n), side, group, depths(parents), -effective)).astype(np.int64)
    old_to_new = inverse_permutation(new_to_old)
    new_parents = permuted_parents(parents, new_to_old, old_to_new)
    assert np.all(new_parents < np.arange(n)), "order is not parents-first"
    eff = effective[new_to_old]
    assert np.all(np.diff(eff) <= 0), "order is not sorted by effective importance"
    partner = np.full(n, -1, np.int64)
    partner[old_to_new[pairs[:, 0]]] = old_to_new[pairs[:, 1]]
    partner[old_to_new[pairs[:, 1]]] = old_to_new[pairs[:, 0]]
    return Order(new_to_old=new_to_old, old_to_new=old_to_new, parents=new_parents, effective=eff,
                 partner=partner)


def pair_boundary(order: Order, k: int) -> int:
    """The largest k' <= k whose prefix keeps both sides of every pair it keeps one side of
    (at least 1; when only a pair of roots fits, both of them)."""
    if order.partner is None:
        return k
    partner = order.partner
    position = np.arange(len(partner))
    # a prefix k' is whole when no position below k' has its partner at k' or beyond
    reach = np.maximum.accumulate(np.where(partner >= 0, partner, position))
    whole = np.flatnonzero(reach[:k] < np.arange(1, k + 1)) + 1
    if len(whole):
        return int(whole[-1])
    return int(np.flatnonzero(reach < np.arange(1, len(partner) + 1))[0]) + 1


def threshold_exact(order: Order, k: int) -> bool:
    """Whether `effective >= effective[k-1]` selects exactly the first k joints."""
    return bool(k == len(order.effective) or order.effective[k] < order.effective[k - 1])
