"""The greedy removal order against brute force: every removal sequence, measured from scratch
with the runtime loop (which reproduces the LOD skins)."""

from __future__ import annotations

import numpy as np
import pytest
from gltf_builder import Builder

from skellod_cli import analyze, anim
from skellod_cli import skeleton as skeleton_mod
from skellod_cli.ops import removal, runtime
from skellod_cli.ops.order import sort

# Hips
# ├── Spine ── Chest ──┬── Head
# │                    └── Arm ── Hand
# └── (Mount, not a joint: offset and animated) ── Tail ── Tip
TREE = {"Hips": {"Spine": {"Chest": {"Head": {}, "Arm": {"Hand": {}}}}}}
FPS = 8.0


def _rotations(rng, n, spread=0.7):
    axis = rng.normal(size=(n, 3))
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    half = rng.uniform(-spread, spread, size=(n, 1))
    return np.concatenate([axis * np.sin(half), np.cos(half)], axis=1)


def small_rig(seed):
    """The tree above, 80 vertices with 1-4 random influences, one clip turning every joint."""
    rng = np.random.default_rng(seed)
    b = Builder()
    j = b.tree(TREE)
    mount = b.node("Mount", parent=j["Hips"], translation=[0.0, -0.5, -0.3])
    j["Tail"] = b.node("Tail", parent=mount, translation=[0, -1, 0])
    j["Tip"] = b.node("Tip", parent=j["Tail"], translation=[0, -1, 0])
    joints = list(j.values())
    skin = b.skin(joints)
    world = b.world_matrices()[joints]
    n = 80
    home = rng.integers(0, len(joints), n)
    positions = world[home, :3, 3] + rng.normal(scale=0.3, size=(n, 3))
    influences = np.stack([home] + [rng.integers(0, len(joints), n) for _ in range(3)], 1)
    weights = rng.uniform(0.05, 1.0, size=(n, 4)) * (rng.uniform(size=(n, 4)) < 0.6)
    weights[:, 0] += 0.5
    weights /= weights.sum(axis=1, keepdims=True)
    b.skinned_mesh(skin, positions, influences, weights, name="Body")
    times = np.array([0.0, 0.5, 1.0])
    channels = [(node, "rotation", times, _rotations(rng, 3), "LINEAR") for node in joints]
    channels.append((mount, "translation", times, [[0, -0.5, -0.3], [0.2, -0.5, 0], [0, -0.7, -0.3]],
                     "LINEAR"))
    b.channels(channels, name="Wiggle")
    return b.document()


class Reference:
    """Deviation of the input mesh for a set of kept joints, from scratch with the runtime loop."""

    def __init__(self, doc):
        self.doc = doc
        self.sk = skeleton_mod.from_gltf(doc.json, doc.name)
        self.times = anim.clip_times(doc, 0, FPS)
        self.pose = anim.sample_locals(doc, 0, self.times)
        self.world = anim.world_matrices(doc, self.pose)
        self.node = anim.skinned_nodes(doc)[0]
        self.full = anim.skinned_positions(doc, self.node, self.pose, self.world)[0]
        prim = doc.json["meshes"][doc.json["nodes"][self.node]["mesh"]]["primitives"][0]
        joints, weights = anim.influences(doc, prim, len(self.sk))
        self.weighted = [set(np.flatnonzero(((joints == i) & (weights > 0)).any(axis=1)))
                         for i in range(len(self.sk))]
        self.cache = {}

    def per_vertex(self, kept: frozenset) -> np.ndarray:
        if kept not in self.cache:
            mask = np.zeros(len(self.sk), bool)
            mask[list(kept)] = True
            order = sort(np.where(mask, 2.0, 1.0), self.sk.parents)
            r = runtime.rig(self.sk, order, anim.first_skin_ibms(self.doc, self.sk))
            local = runtime.joint_locals(self.world, r.nodes, r.parents)
            base = runtime.joint_bases(self.world, r.nodes, r.parents)
            played = self.world.copy()
            played[:, r.nodes] = runtime.update_count(local, r.parents, r.rest_relative,
                                                      len(kept), base, r.pinned)
            got = anim.skinned_positions(self.doc, self.node, self.pose, played)[0]
            self.cache[kept] = np.linalg.norm(got - self.full, axis=-1).max(axis=0)
        return self.cache[kept]

    def subtree(self, j: int) -> set[int]:
        out = {j}
        for i in range(j + 1, len(self.sk)):
            if self.sk.parents[i] in out:
                out.add(i)
        return out

    def key(self, kept: frozenset, j: int) -> tuple[float, float]:
        """(deviation of the whole surface, of the vertices removing j moves) once j is gone."""
        dev = self.per_vertex(kept - {j})
        moved = set().union(*(self.weighted[i] for i in self.subtree(j)))
        return float(dev.max()), float(dev[sorted(moved)].max(initial=0.0))

    def best_sequence(self) -> tuple[list, list[int]]:
        """The removal sequence with the smallest keys, step by step, out of every sequence."""
        sk = self.sk
        everything = frozenset(range(len(sk)))
        best: list = [None, None]

        def walk(kept, keys, sequence):
            leaves = [j for j in kept if sk.parents[j] >= 0
                      and not any(sk.parents[c] == j for c in kept)]
            if not leaves:
                if best[0] is None or keys < best[0]:
                    best[0], best[1] = keys, sequence
                return
            for j in leaves:
                walk(kept - {j}, keys + [self.key(kept, j)], sequence + [j])

        walk(everything, [], [])
        return best[0], best[1]


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_greedy_order_equals_brute_force(seed):
    doc = small_rig(seed)
    ref = Reference(doc)
    sk = ref.sk
    surface, _ = analyze.surface(doc, sk, [0], FPS)
    result = removal.greedy(sk.parents, analyze.skin_roots(sk), np.zeros((0, 2), np.int64),
                            surface, analyze.tie_rank(sk, np.zeros((0, 2))))
    keys, sequence = ref.best_sequence()
    assert [int(s[0]) for s in result.steps] == sequence
    expected = np.maximum.accumulate([k[0] for k in keys])
    np.testing.assert_allclose(result.error, expected, rtol=1e-4, atol=1e-5)


def test_sequence_errors_match_the_runtime_loop():
    doc = small_rig(4)
    ref = Reference(doc)
    sk = ref.sk
    surface, _ = analyze.surface(doc, sk, [0], FPS)
    sequence = [sk.names.index(n) for n in ("Tip", "Tail", "Hand", "Arm", "Head", "Chest", "Spine")]
    errors = removal.sequence_errors(sk.parents, analyze.skin_roots(sk), surface, sequence)
    kept = set(range(len(sk)))
    expected = []
    for j in sequence:
        kept.discard(j)
        expected.append(ref.per_vertex(frozenset(kept)).max())
    np.testing.assert_allclose(errors, np.maximum.accumulate(expected), rtol=1e-4, atol=1e-5)


def mirrored_rig():
    """Root ── Spine, with Arm_L ── Hand_L and Arm_R ── Hand_R mirrored across x = 0, mesh and
    animation mirrored too."""
    rng = np.random.default_rng(5)
    b = Builder()
    root = b.node("Root")
    spine = b.node("Spine", parent=root, translation=[0, 1, 0])
    arm_l = b.node("Arm_L", parent=spine, translation=[1, 0.2, 0])
    hand_l = b.node("Hand_L", parent=arm_l, translation=[1, 0, 0.1])
    arm_r = b.node("Arm_R", parent=spine, translation=[-1, 0.2, 0])
    hand_r = b.node("Hand_R", parent=arm_r, translation=[-1, 0, 0.1])
    joints = [root, spine, arm_l, hand_l, arm_r, hand_r]
    skin = b.skin(joints)
    world = b.world_matrices()[joints]
    n = 30
    home = rng.integers(0, 4, n)  # Root, Spine, Arm_L, Hand_L
    left = world[home, :3, 3] + rng.normal(scale=0.2, size=(n, 3))
    left[:, 0] = np.abs(left[:, 0]) + 0.05
    other = np.where(home >= 2, home - 1, home)
    weights = np.stack([np.full(n, 0.7), np.full(n, 0.3)], 1)
    flip = np.array([0, 1, 4, 5])  # a left joint's mirror
    positions = np.vstack([left, left * [-1, 1, 1]])
    influences = np.vstack([np.stack([home, other], 1), np.stack([flip[home], flip[other]], 1)])
    b.skinned_mesh(skin, positions, influences, np.vstack([weights, weights]), name="Body")
    times = np.array([0.0, 0.5, 1.0])
    channels = []
    for a, m in ((spine, None), (arm_l, arm_r), (hand_l, hand_r)):
        q = _rotations(rng, 3)
        if m is None:
            q[:, 1:3] = 0.0  # the spine turns about x only: its own mirror
            q /= np.linalg.norm(q, axis=1, keepdims=True)
        channels.append((a, "rotation", times, q, "LINEAR"))
        if m is not None:
            channels.append((m, "rotation", times, q * [1, -1, -1, 1], "LINEAR"))
    b.channels(channels, name="Flap")
    return b


def test_a_mirrored_rig_gets_mirrored_importances(tmp_path):
    path = mirrored_rig().write(tmp_path / "mirrored.glb")
    result = analyze.analyze(path, analyze.AnalyzeOptions(fps=FPS))
    values = result.importance
    assert result.pairs == [("Arm_L", "Arm_R"), ("Hand_L", "Hand_R")]
    assert values["Arm_L"] == values["Arm_R"] and values["Hand_L"] == values["Hand_R"]
    assert values["Hand_L"] < values["Arm_L"] < values["Spine"] < values["Root"]


# Hips ── Spine ──┬── Neck ── Head ── Jaw        body skin: every joint
#                 └── Arm ── Hand                hat skin: Head, Jaw (Head is its root)
TWO_SKINS = {"Hips": {"Spine": {"Neck": {"Head": {"Jaw": {}}}, "Arm": {"Hand": {}}}}}


def two_skin_rig(seed):
    """The tree above: a body mesh on every joint and a hat mesh on a skin rooted at Head, which
    the hat's LOD skins keep animated while the body's fold Head away like any joint."""
    rng = np.random.default_rng(seed)
    b = Builder()
    j = b.tree(TWO_SKINS)
    joints = list(j.values())
    world = b.world_matrices()
    for names, n in ((list(j), 60), (["Head", "Jaw"], 30)):
        skin = b.skin([j[name] for name in names])
        home = rng.integers(0, len(names), n)
        positions = world[[j[names[h]] for h in home], :3, 3] + rng.normal(scale=0.3, size=(n, 3))
        influences = np.stack([home, rng.integers(0, len(names), n)], 1)
        weights = np.stack([np.full(n, 0.7), np.full(n, 0.3)], 1)
        b.skinned_mesh(skin, positions, influences, weights, name=f"Mesh{len(names)}")
    times = np.array([0.0, 0.5, 1.0])
    b.channels([(node, "rotation", times, _rotations(rng, 3), "LINEAR") for node in joints],
               name="Wiggle")
    return b.document()


class LodReference(Reference):
    """Deviation for a set of kept joints from the LOD skins build writes (`rebind.skin_lod`, one
    per skin, each keeping its own roots), skinned with the input's joint matrices."""

    def __init__(self, doc):
        self.doc = doc
        self.sk = skeleton_mod.from_gltf(doc.json, doc.name)
        self.times = anim.clip_times(doc, 0, FPS)
        self.world = anim.world_matrices(doc, anim.sample_locals(doc, 0, self.times))
        self.prims = []
        for node in anim.skinned_nodes(doc):
            s = doc.json["nodes"][node]["skin"]
            prim = doc.json["meshes"][doc.json["nodes"][node]["mesh"]]["primitives"][0]
            joints, weights = anim.influences(doc, prim, len(self.sk.skins[s]))
            self.prims.append((s, anim.primitive_points(doc, prim, None), joints, weights,
                               anim.skin_matrices(doc, s, self.world)))
        self.full = np.concatenate([anim.skin_points(x, jo, w, m) for _, x, jo, w, m in self.prims],
                                   axis=1)
        skeleton_joints = np.concatenate([self.sk.skins[s][jo] for s, _, jo, _, _ in self.prims])
        weights = np.concatenate([w for _, _, _, w, _ in self.prims])
        self.weighted = [set(np.flatnonzero(((skeleton_joints == i) & (weights > 0)).any(axis=1)))
                         for i in range(len(self.sk))]
        self.cache = {}

    def per_vertex(self, kept: frozenset) -> np.ndarray:
        from skellod_cli.ops import rebind

        if kept not in self.cache:
            mask = np.zeros(len(self.sk), bool)
            mask[list(kept)] = True
            order = sort(np.where(mask, 2.0, 1.0), self.sk.parents)
            got = []
            for s, x, jo, w, m in self.prims:
                lod = rebind.skin_lod(self.sk, order, s, len(kept))
                got.append(anim.skin_points(x, lod.entries[lod.remap[jo]], w, m))
            got = np.concatenate(got, axis=1)
            self.cache[kept] = np.linalg.norm(got - self.full, axis=-1).max(axis=0)
        return self.cache[kept]


@pytest.mark.parametrize("seed", [1, 2])
def test_a_skin_rooted_inside_the_skeleton_pins_its_root_for_its_own_vertices_only(seed):
    doc = two_skin_rig(seed)
    ref = LodReference(doc)
    sk = ref.sk
    surface, _ = analyze.surface(doc, sk, [0], FPS)
    result = removal.greedy(sk.parents, analyze.skin_roots(sk), np.zeros((0, 2), np.int64),
                            surface, analyze.tie_rank(sk, np.zeros((0, 2))))
    keys, sequence = ref.best_sequence()
    assert [int(s[0]) for s in result.steps] == sequence
    np.testing.assert_allclose(result.error, np.maximum.accumulate([k[0] for k in keys]),
                               rtol=1e-4, atol=1e-5)
    # what build's LOD skins give, for every prefix of the order analyze's sidecar makes
    steps = [int(s[0]) for s in result.steps]
    for i in range(len(steps)):
        kept = set(range(len(sk))) - set(steps[:i + 1])
        lod = removal.lod_deviation(surface, sk.parents, analyze.skin_roots(sk),
                                    np.isin(np.arange(len(sk)), sorted(kept)), 4)
        np.testing.assert_allclose(lod.max(), ref.per_vertex(frozenset(kept)).max(), rtol=1e-4,
                                   atol=1e-5)


def _swaps(sk, partner, kept):
    """Every kept set of at most as many joints that trades one removable unit of `kept` (a leaf,
    or a pair of leaves) for one unit that could come back (a joint, or pair, whose parents are
    kept): (J,) bool masks."""
    n = len(sk)
    kept_children = np.bincount(sk.parents[(sk.parents >= 0) & kept], minlength=n)

    def units(candidates):
        out = []
        for j in np.flatnonzero(candidates):
            p = partner[j]
            if p < 0:
                out.append([j])
            elif j < p and candidates[p]:
                out.append([j, p])
        return out

    leaves = kept & (sk.parents >= 0) & (kept_children == 0)
    addable = ~kept & np.isin(sk.parents, np.flatnonzero(kept))
    for out in units(leaves):
        for back in units(addable):
            if len(back) <= len(out) and not np.isin(sk.parents[back], out).any():
                mask = kept.copy()
                mask[out], mask[back] = False, True
                yield mask


def test_no_single_swap_improves_the_humanoid_at_half_and_a_quarter_of_the_bones():
    from conftest import SAMPLES

    from skellod_cli import character
    from skellod_cli.gltf_io import read
    from skellod_cli.ops import mirror

    doc = read(SAMPLES / "humanoid" / "humanoid.glb")
    sk = skeleton_mod.from_gltf(doc.json, doc.name)
    pairs = character.mirror_pairs(doc, sk)
    surface, _ = analyze.surface(doc, sk, [0, 1], 10.0)
    pinned = analyze.skin_roots(sk)
    result = removal.greedy(sk.parents, pinned, pairs, surface, analyze.tie_rank(sk, pairs))
    partner = mirror.partners(pairs, len(sk))
    removed = np.concatenate([[0], np.cumsum([len(s) for s in result.steps])])
    for share in (0.5, 0.25):
        steps = int(np.flatnonzero(len(sk) - removed <= round(share * len(sk)))[0])
        kept = np.ones(len(sk), bool)
        kept[np.concatenate(result.steps[:steps])] = False
        assert kept.sum() <= round(share * len(sk))
        error = removal.lod_deviation(surface, sk.parents, pinned, kept, 4).max()
        others = [removal.lod_deviation(surface, sk.parents, pinned, m, 4).max()
                  for m in _swaps(sk, partner, kept)]
        assert len(others) >= 5
        assert error <= min(others) + 1e-9
