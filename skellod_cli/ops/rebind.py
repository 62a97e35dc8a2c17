"""Rebinding a skin to the importance order, whole or cut to the first k joints."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from skellod_cli.ops.order import Order
from skellod_cli.ops.reduce import fold_targets
from skellod_cli.skeleton import Skeleton, inverse_permutation


@dataclass(frozen=True)
class SkinLod:
    """One output skin.

    entries    (J_l,) int64  for each joint of the output skin, its entry in the input skin's
                             `joints` (and so its inverse bind matrix): the prefix of the skin's
                             joints in the order, then the skin's own roots that fell outside it
    positions  (J_l,) int64  position of each output joint in the order (the manifest's `joints`)
    remap      (J_s,) int64  for each input skin entry, the output skin entry its weights go to:
                             the one array applied to every JOINTS_n of every primitive
    """

    entries: np.ndarray
    positions: np.ndarray
    remap: np.ndarray


def skin_lod(skeleton: Skeleton, order: Order, skin: int, k: int) -> SkinLod:
    """The output skin `skin` keeping the first `k` joints of `order` (k = J rebinds the whole skin)."""
    joints = skeleton.skins[skin]                    # (J_s,) skeleton joint of each entry
    positions = order.old_to_new[joints]             # (J_s,) position of each entry in the order
    by_position = np.argsort(positions, kind="stable")
    parents = skeleton.skin_parents(skin)
    # (1) Mark: the prefix, plus the skin's roots so every dropped joint has a kept ancestor.
    kept = (positions < k) | (parents < 0)
    # (2) Close over ancestors: in a parents-first order a kept joint's ancestors are kept already,
    # except across the skin's roots, which are kept by (1).
    target = fold_targets(kept, parents)
    # (3) Remap: output entries are the kept ones, prefix first (in order), then the extra roots.
    in_prefix = by_position[positions[by_position] < k]
    extra = by_position[(positions[by_position] >= k) & kept[by_position]]
    entries = np.concatenate([in_prefix, extra]).astype(np.int64)
    remap = inverse_permutation(entries, len(joints))[target]
    assert np.all(remap >= 0), "a folded joint has no output entry"
    return SkinLod(entries=entries, positions=positions[entries], remap=remap)
