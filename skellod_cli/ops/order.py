"""The importance order: parents first, most important first, so every prefix is a sub-skeleton."""

from __future__ import annotations

import heapq
from dataclasses import dataclass

import numpy as np

from skellod_cli.skeleton import NO_PARENT, inverse_permutation, permuted_parents


@dataclass(frozen=True)
class Order:
    """A permutation of the joints.

    new_to_old  (J,) int64  input joint at each new position
    old_to_new  (J,) int64  new position of each input joint: the one remap applied everywhere
    parents     (J,) int64  parent of each new position, parents[i] < i
    effective   (J,) float64 effective importance in the new order, non-increasing
    """

    new_to_old: np.ndarray
    old_to_new: np.ndarray
    parents: np.ndarray
    effective: np.ndarray


def sort(effective: np.ndarray, parents: np.ndarray) -> Order:
    """Joints by effective importance, descending; ties parent-first, then by input position.

    A joint becomes available once its parent is placed; of the available joints the one with
    the highest effective importance (then the lowest input position) goes next. Because the
    effective importance never grows from parent to child, the result is also sorted by it.
    effective (J,) float64, parents (J,) int64 parents-first.
    """
    n = len(parents)
    children: list[list[int]] = [[] for _ in range(n)]
    ready: list[tuple[float, int]] = []
    for i, p in enumerate(parents):
        if p == NO_PARENT:
            ready.append((-effective[i], i))
        else:
            children[p].append(i)
    heapq.heapify(ready)
    new_to_old = np.empty(n, np.int64)
    for k in range(n):
        _, i = heapq.heappop(ready)
        new_to_old[k] = i
        for c in children[i]:
            heapq.heappush(ready, (-effective[c], c))
    old_to_new = inverse_permutation(new_to_old)
    new_parents = permuted_parents(parents, new_to_old, old_to_new)
    assert np.all(new_parents < np.arange(n)), "order is not parents-first"
    eff = effective[new_to_old]
    assert np.all(np.diff(eff) <= 0), "order is not sorted by effective importance"
    return Order(new_to_old=new_to_old, old_to_new=old_to_new, parents=new_parents, effective=eff)


def threshold_exact(order: Order, k: int) -> bool:
    """Whether `effective >= effective[k-1]` selects exactly the first k joints."""
    return bool(k == len(order.effective) or order.effective[k] < order.effective[k - 1])
