"""Nested VIPM LODs: layout invariants, triangle targets, closed seams, both backends."""

from __future__ import annotations

import ctypes
import importlib.util
import warnings
from itertools import pairwise
from pathlib import Path

import numpy as np
import pytest
from conftest import sample
from hypothesis import given, settings
from hypothesis import strategies as st

from skellod_cli.ops import simplify as S
from skellod_cli.ops import surface

FOX = sample("Fox.glb")


def installed(backend: str) -> bool:
    if backend in S.PREFERRED:
        try:
            S.load_core(backend)
        except ImportError:
            return False
        return True
    return importlib.util.find_spec("fast_simplification") is not None


INSTALLED = [b for b in S.BACKENDS[1:] if installed(b)]
BACKENDS = [pytest.param(b, marks=pytest.mark.skipif(b not in INSTALLED, reason="not installed"))
            for b in S.BACKENDS[1:]]
FRACTIONS = [1.0, 0.5, 0.25, 0.1]


# -- meshes built in code --------------------------------------------------------------------


def uv_sphere(rows: int = 16, cols: int = 24):
    """Unit sphere split like a glTF export: a UV seam (column `cols` repeats column 0) and one
    pole vertex per column. Returns positions (n, 3) f32, indices (3t,), uv (n, 2)."""
    theta = np.linspace(0.0, np.pi, rows + 1)
    phi = np.linspace(0.0, 2 * np.pi, cols + 1)
    s, c = np.sin(theta), np.cos(theta)
    s[[0, -1]] = 0.0  # exact poles, so all pole vertices share one position
    ring = phi.copy()
    ring[-1] = 0.0  # the seam column has column 0's positions bit for bit
    pos = np.stack([np.outer(s, np.cos(ring)), np.outer(s, np.sin(ring)),
                    np.repeat(c[:, None], cols + 1, axis=1)], axis=-1).reshape(-1, 3)
    uv = np.stack(np.meshgrid(phi / (2 * np.pi), theta / np.pi), axis=-1).reshape(-1, 2)
    r, k = np.meshgrid(np.arange(rows), np.arange(cols), indexing="ij")
    a, b = r * (cols + 1) + k, (r + 1) * (cols + 1) + k
    lower = np.stack([a, b, b + 1], axis=-1)[r < rows - 1]  # the south pole row has no lower triangle
    upper = np.stack([a, b + 1, a + 1], axis=-1)[r > 0]  # the north pole row has no upper triangle
    return pos.astype(np.float32), np.concatenate([lower, upper]).reshape(-1), uv


def cylinder(cols: int = 32, rows: int = 8, rings: int = 3, caps: bool = True):
    """Tessellated cylinder: side with a UV seam, caps split from the side by their normals
    (a hard edge) and tessellated in rings. Returns positions (n, 3) f32, indices, normals."""
    ang = np.linspace(0.0, 2 * np.pi, cols + 1)
    ang[-1] = 0.0
    xy = np.stack([np.cos(ang), np.sin(ang)], axis=1).astype(np.float32)
    z = np.linspace(-1.0, 1.0, rows + 1, dtype=np.float32)
    side = np.concatenate([np.tile(xy, (rows + 1, 1)), np.repeat(z, cols + 1)[:, None]], axis=1)
    r, k = np.meshgrid(np.arange(rows), np.arange(cols), indexing="ij")
    a, b = (r * (cols + 1) + k).ravel(), ((r + 1) * (cols + 1) + k).ravel()
    tris = [np.stack([a, a + 1, b + 1], 1), np.stack([a, b + 1, b], 1)]
    pos, nrm = [side], [np.concatenate([np.tile(xy, (rows + 1, 1)), np.zeros((len(side), 1))], 1)]
    if caps:
        radii = np.linspace(0.0, 1.0, rings + 1, dtype=np.float32)[1:]
        for zc, sign in ((z[-1], 1.0), (z[0], -1.0)):
            base = sum(len(p) for p in pos)
            ring_xy = (radii[:, None, None] * xy[None, :cols]).reshape(-1, 2)
            cap = np.concatenate([[[0.0, 0.0, zc]], np.c_[ring_xy, np.full(len(ring_xy), zc)]])
            pos.append(cap.astype(np.float32))
            nrm.append(np.tile([0.0, 0.0, sign], (len(cap), 1)))
            k = np.arange(cols)
            kn = (k + 1) % cols
            fan = np.stack([np.zeros(cols, int), 1 + k, 1 + kn], 1)
            i, k2 = np.meshgrid(np.arange(rings - 1), k, indexing="ij")
            i, k2 = i.ravel(), k2.ravel()
            p0, p1 = 1 + i * cols + k2, 1 + i * cols + (k2 + 1) % cols
            q0, q1 = p0 + cols, p1 + cols
            band = np.concatenate([np.stack([p0, q0, q1], 1), np.stack([p0, q1, p1], 1)])
            cap_tris = np.concatenate([fan, band]) + base
            tris.append(cap_tris if sign > 0 else cap_tris[:, ::-1])
    return (np.concatenate(pos).astype(np.float32), np.concatenate(tris).reshape(-1),
            np.concatenate(nrm).astype(np.float32))


def grid(size: int = 20):
    """Flat (size x size)-quad grid in z = 0: positions (n, 3) f32, indices."""
    g = np.linspace(0.0, 1.0, size + 1, dtype=np.float32)
    x, y = np.meshgrid(g, g)
    pos = np.stack([x.ravel(), y.ravel(), np.zeros(x.size, np.float32)], axis=1)
    r, k = np.meshgrid(np.arange(size), np.arange(size), indexing="ij")
    a, b = (r * (size + 1) + k).ravel(), ((r + 1) * (size + 1) + k).ravel()
    return pos, np.concatenate([np.stack([a, a + 1, b + 1], 1), np.stack([a, b + 1, b], 1)]).ravel()


def fox():
    """POSITION of the Khronos Fox (unindexed: every corner its own vertex) and its indices."""
    import pygltflib  # a dependency: its absence is a failure, not a skip

    gltf = pygltflib.GLTF2().load(str(FOX))
    prim = gltf.meshes[0].primitives[0]
    acc = gltf.accessors[prim.attributes.POSITION]
    view = gltf.bufferViews[acc.bufferView]
    blob = gltf.binary_blob()
    start = (view.byteOffset or 0) + (acc.byteOffset or 0)
    pos = np.frombuffer(blob, np.float32, acc.count * 3, start).reshape(-1, 3).copy()
    if prim.indices is None:
        return pos, np.arange(len(pos))
    ia = gltf.accessors[prim.indices]
    iv = gltf.bufferViews[ia.bufferView]
    dtype = {5121: np.uint8, 5123: np.uint16, 5125: np.uint32}[ia.componentType]
    return pos, np.frombuffer(blob, dtype, ia.count, (iv.byteOffset or 0) + (ia.byteOffset or 0))


MESHES = {"sphere": lambda: uv_sphere()[:2], "cylinder": lambda: cylinder()[:2], "fox": fox}


# -- checks ------------------------------------------------------------------------------------


def input_lods(layout: S.VipmLayout) -> list[np.ndarray]:
    """Each LOD's triangle list in input vertex numbering."""
    return [layout.order[i.astype(np.int64)] for i in layout.indices]


def check_layout(layout: S.VipmLayout, pos, idx, fractions):
    n, t0 = len(pos), len(idx) // 3
    order = layout.order
    assert order.dtype == np.int64 and not order.flags.writeable
    assert np.array_equal(np.sort(order), np.arange(n)), "order is a permutation"
    assert layout.prefix[0] == n and len(layout.prefix) == len(fractions)
    assert all(a >= b for a, b in pairwise(layout.prefix)), "prefixes non-increasing"
    # LOD0 is the input triangles, unchanged and in input order
    assert np.array_equal(order[layout.indices[0].astype(np.int64)], np.asarray(idx))
    for k, lod in enumerate(layout.indices):
        assert lod.dtype == np.uint32 and lod.size % 3 == 0 and not lod.flags.writeable
        assert lod.size == 0 or int(lod.max()) < layout.prefix[k], f"LOD {k} leaves its prefix"
        if k:
            # the prefix is exactly the vertices the LOD uses, and they are the previous LOD's
            assert np.array_equal(np.unique(lod), np.arange(layout.prefix[k])), f"LOD {k} prefix"
            assert np.isin(lod, layout.indices[k - 1]).all(), f"LOD {k} not nested in LOD {k - 1}"
    # every output vertex is an input vertex: the shared buffer is positions[order]
    reordered = pos[order]
    for lod in layout.indices:
        assert np.array_equal(reordered[lod], pos[order[lod]])
    errors = np.asarray(layout.errors)
    assert errors[0] == 0 and np.isfinite(errors).all() and (np.diff(errors) >= 0).all()
    if t0 >= 200:
        for k, f in enumerate(fractions):
            target = max(1, int(np.floor(f * t0 + 0.5)))
            got = layout.triangle_counts[k]
            assert abs(got - target) <= 0.05 * target, f"LOD {k}: {got} triangles, target {target}"


def welded_open_vertices(idx, wid) -> set[int]:
    return set(S.boundary_edges(idx, wid).ravel().tolist())


def check_seams_closed(layout: S.VipmLayout, pos, idx):
    """Welded by position, no LOD has an open edge that does not lie on the input's open border."""
    wid, _ = S.weld_positions(pos)
    border = welded_open_vertices(idx, wid)
    for k, lod in enumerate(input_lods(layout)):
        opened = welded_open_vertices(lod, wid) - border
        assert not opened, f"LOD {k} opens {len(opened)} welded vertices (a seam came apart)"


# -- tests -------------------------------------------------------------------------------------


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("name", list(MESHES))
def test_invariants_targets_and_seams(name, backend):
    pos, idx = MESHES[name]()
    layout = S.vipm_lods(pos, idx, FRACTIONS, options=S.SimplifyOptions(backend=backend))
    assert layout.backend == backend
    check_layout(layout, pos, idx, FRACTIONS)
    check_seams_closed(layout, pos, idx)


@pytest.mark.parametrize("name", ["sphere", "cylinder"])
@pytest.mark.parametrize("backend", BACKENDS)
def test_closed_meshes_stay_closed(name, backend):
    pos, idx = MESHES[name]()
    wid, _ = S.weld_positions(pos)
    assert len(S.boundary_edges(idx, wid)) == 0 and len(S.boundary_edges(idx)) > 0  # seams only
    layout = S.vipm_lods(pos, idx, FRACTIONS, options=S.SimplifyOptions(backend=backend))
    for lod in input_lods(layout):
        assert len(S.boundary_edges(lod, wid)) == 0


def test_sphere_seam_sides_keep_their_uvs():
    # meshoptimizer follows the seam, so no triangle takes a corner from the far side of it
    pos, idx, uv = uv_sphere()
    layout = S.vipm_lods(pos, idx, FRACTIONS, options=S.SimplifyOptions(backend="meshoptimizer"))
    for lod in input_lods(layout):
        u = uv[lod.reshape(-1, 3), 0]
        assert (u.max(axis=1) - u.min(axis=1)).max() < 0.5


@pytest.mark.parametrize("backend", BACKENDS)
def test_open_borders(backend):
    pos, idx, _ = cylinder(caps=False)
    wid, _ = S.weld_positions(pos)
    border = S.boundary_edges(idx, wid)
    assert len(border) == 2 * 32
    free = S.vipm_lods(pos, idx, FRACTIONS, options=S.SimplifyOptions(backend=backend))
    check_layout(free, pos, idx, FRACTIONS)
    check_seams_closed(free, pos, idx)
    locked = S.vipm_lods(pos, idx, [1.0, 0.5],
                         options=S.SimplifyOptions(backend=backend, lock_border=True))
    check_layout(locked, pos, idx, [1.0, 0.5])
    for lod in input_lods(locked):
        assert np.array_equal(S.boundary_edges(lod, wid), border), "locked border changed"


@pytest.mark.parametrize("backend", BACKENDS)
def test_deterministic(backend):
    pos, idx, nrm = cylinder()
    opts = S.SimplifyOptions(backend=backend)
    a = S.vipm_lods(pos, idx, FRACTIONS, nrm, options=opts)
    b = S.vipm_lods(pos.copy(), idx.copy(), list(FRACTIONS), nrm.copy(), options=opts)
    assert np.array_equal(a.order, b.order) and a.prefix == b.prefix and a.errors == b.errors
    assert all(np.array_equal(x, y) for x, y in zip(a.indices, b.indices, strict=True))


def test_attributes_weigh_in():
    pos, idx, nrm = cylinder()
    plain = S.vipm_lods(pos, idx, FRACTIONS)
    shaded = S.vipm_lods(pos, idx, FRACTIONS, nrm, np.full(3, 2.0))
    check_layout(shaded, pos, idx, FRACTIONS)
    check_seams_closed(shaded, pos, idx)
    assert not np.array_equal(input_lods(plain)[2], input_lods(shaded)[2])
    # a zero weight switches an attribute off
    off = S.vipm_lods(pos, idx, FRACTIONS, nrm, np.zeros(3))
    assert all(np.array_equal(x, y) for x, y in zip(plain.indices, off.indices, strict=True))


def test_vipm_order_is_coarsest_first_then_first_use():
    pos, idx, _ = uv_sphere()
    extra = np.array([[5.0, 5.0, 5.0], [6.0, 6.0, 6.0]], np.float32)  # no triangle uses these
    pos = np.concatenate([pos, extra])
    layout = S.vipm_lods(pos, idx, FRACTIONS)
    unused = np.setdiff1d(np.arange(len(pos)), idx)  # the extras and two pole vertices
    assert len(unused) == 4
    assert np.array_equal(layout.order[-4:], unused), "unused vertices last, in input order"
    prefix = (*layout.prefix, 0)
    for k, lod in enumerate(layout.indices):
        # the vertices LOD k adds appear in its index buffer in increasing order of first use
        _, at = np.unique(lod, return_index=True)
        first_seen = lod[np.sort(at)]
        added = first_seen[(first_seen >= prefix[k + 1]) & (first_seen < prefix[k])]
        assert np.array_equal(added, np.arange(prefix[k + 1], prefix[k] - (0 if k else 4)))


def test_degenerate_inputs_are_not_errors():
    pos, idx, _ = uv_sphere(rows=3, cols=3)  # 9 triangles... then fewer than MIN_TRIANGLES
    small = idx[: 3 * (S.MIN_TRIANGLES - 1)]
    layout = S.vipm_lods(pos, small, [1.0, 0.5, 0.1])
    assert all(np.array_equal(i, layout.indices[0]) for i in layout.indices)
    assert layout.errors == (0.0, 0.0, 0.0)
    empty = S.vipm_lods(pos, np.zeros(0, np.uint32), [1.0, 0.5])
    assert empty.prefix == (len(pos), 0) and all(i.size == 0 for i in empty.indices)
    nothing = S.vipm_lods(np.zeros((0, 3), np.float32), [], [1.0])
    assert nothing.order.size == 0 and nothing.prefix == (0,)
    pos, idx = MESHES["sphere"]()
    same = S.vipm_lods(pos, idx, [1.0, 1.0, 0.5])
    assert np.array_equal(same.indices[0], same.indices[1])
    assert same.prefix[:2] == (len(pos), len(np.unique(idx)))


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"fractions": [0.5]}, "fractions\\[0\\]"),
        ({"fractions": [1.0, 0.2, 0.5]}, "not increase"),
        ({"fractions": [1.0, 0.0]}, "not increase"),
        ({"indices": np.array([0, 1, 999])}, "indices must lie"),
        ({"indices": np.array([0, 1])}, "multiple of 3"),
        ({"attributes": np.zeros((1, 3))}, "attributes must be"),
        ({"attributes": "many"}, "at most 32"),
    ],
)
def test_bad_arguments(kwargs, message):
    pos, idx = MESHES["sphere"]()
    args = {"positions": pos, "indices": idx, "fractions": FRACTIONS, **kwargs}
    if isinstance(args.get("attributes"), str):
        args["attributes"] = np.zeros((len(pos), 33), np.float32)
    with pytest.raises(ValueError, match=message):
        S.vipm_lods(**args)
    with pytest.raises(ValueError, match="backend"):
        S.SimplifyOptions(backend="quadrics")


def no_core(name):
    raise ImportError(f"{name} is not installed")


def test_auto_falls_back_with_one_notice(monkeypatch):
    monkeypatch.setattr(S, "load_core", no_core)
    pos, idx = MESHES["sphere"]()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        layout = S.vipm_lods(pos, idx, FRACTIONS)
    assert layout.backend == "fast-simplification"
    notices = [w for w in caught if issubclass(w.category, S.BackendFallbackWarning)]
    assert len(notices) == 1 and "\n" not in str(notices[0].message)
    assert "skellod[simplify]" in str(notices[0].message)
    for name in S.PREFERRED:
        with pytest.raises(ImportError, match=name):
            S.vipm_lods(pos, idx, FRACTIONS, options=S.SimplifyOptions(backend=name))


@pytest.mark.skipif("meshoptimizer" not in INSTALLED, reason="meshoptimizer is not installed")
def test_auto_takes_the_first_core_that_loads(monkeypatch):
    real = S.load_core

    def only_meshoptimizer(name):
        return real(name) if name == "meshoptimizer" else no_core(name)

    pos, idx = MESHES["sphere"]()
    assert S.vipm_lods(pos, idx, FRACTIONS).backend == next(b for b in INSTALLED)
    monkeypatch.setattr(S, "load_core", only_meshoptimizer)
    with warnings.catch_warnings():
        warnings.simplefilter("error", S.BackendFallbackWarning)
        assert S.vipm_lods(pos, idx, FRACTIONS).backend == "meshoptimizer"


def test_almeshopt_refused_without_avx2(monkeypatch):
    monkeypatch.setattr(S, "_lacks_avx2", lambda: True)
    with pytest.raises(ImportError, match="AVX2"):
        S.load_core("almeshopt")


@pytest.mark.parametrize("name", [b for b in BACKENDS if b.values[0] in S.PREFERRED])
def test_cores_keep_input_vertices_and_reach_targets(name):
    core = S.load_core(name)
    pos, idx = grid(20)
    attrs = np.c_[pos[:, :2], np.ones(len(pos))].astype(np.float32)
    for a, w in ((None, None), (attrs, np.ones(3, np.float32))):
        out, err = core.simplify(idx, pos, len(idx) // 4, a, w)
        assert out.dtype == np.uint32 and out.size % 3 == 0 and 0 < out.size <= len(idx) // 4
        assert np.isin(out, idx).all() and np.isfinite(err) and err >= 0
    locked, _ = core.simplify(idx, pos, len(idx) // 4, vertex_lock=np.ones(len(pos), bool))
    assert locked.size == idx.size
    empty, err = core.simplify(np.zeros(0, np.uint32), pos, 0)
    assert empty.size == 0 and err == 0.0
    cached = core.optimize_vertex_cache(out, len(pos))
    assert np.array_equal(np.sort(cached.reshape(-1, 3), axis=None), np.sort(out, axis=None))


@pytest.mark.skipif("meshoptimizer" not in INSTALLED, reason="meshoptimizer is not installed")
def test_meshopt_signatures_and_calls():
    lib = S.load_meshoptimizer()
    fn = lib.meshopt_simplifyWithAttributes
    assert list(fn.argtypes) == list(S.SIMPLIFY_WITH_ATTRIBUTES_ARGTYPES)
    assert fn.restype is ctypes.c_size_t
    pos, idx = grid(20)
    attrs = np.c_[pos[:, :2], np.ones(len(pos))].astype(np.float32)
    weights = np.ones(3, np.float32)
    # no error limit: reaches the target
    out, err = S.meshopt_simplify(lib, idx, pos, len(idx) // 4, attrs, weights)
    assert out.dtype == np.uint32 and out.size % 3 == 0 and 0 < out.size <= len(idx) // 4
    assert int(out.max()) < len(pos) and np.isfinite(err) and err >= 0
    # a float target_error arrives as a float: a tiny limit on a curved mesh stops it early
    spos, sidx, _ = uv_sphere()
    held, tiny = S.meshopt_simplify(lib, sidx, spos, len(sidx) // 4, spos, weights,
                                    target_error=1e-6)
    assert held.size > len(sidx) // 2 and tiny <= 1e-6
    # the lock array is read: locking every vertex keeps every triangle
    locked, _ = S.meshopt_simplify(lib, idx, pos, len(idx) // 4, attrs, weights,
                                   vertex_lock=np.ones(len(pos), bool))
    assert locked.size == idx.size
    # the package's own wrapper works too once the signature is set
    import meshoptimizer

    dst = np.zeros(idx.size, np.uint32)
    count = meshoptimizer.simplify_with_attributes(
        dst, idx.astype(np.uint32), pos, attrs, weights, target_index_count=len(idx) // 4,
        target_error=3.0e38)
    assert np.array_equal(dst[:count], out)


def test_fast_simplification_collapse_history_matches_its_output():
    fs = pytest.importorskip("fast_simplification")
    pos, idx = MESHES["sphere"]()
    wid, first = S.weld_positions(pos)
    tri = wid[idx].reshape(-1, 3)
    tri = tri[(tri[:, 0] != tri[:, 1]) & (tri[:, 1] != tri[:, 2]) & (tri[:, 2] != tri[:, 0])]
    _, faces, collapses = fs.simplify(pos[first].astype(np.float64), tri.astype(np.int32),
                                      target_count=len(tri) // 4, return_collapses=True)
    root = np.arange(len(first))
    root[collapses[:, 1]] = collapses[:, 0]
    for _ in range(64):
        root = root[root]
    relabelled = root[tri]
    relabelled = relabelled[(relabelled[:, 0] != relabelled[:, 1])
                            & (relabelled[:, 1] != relabelled[:, 2])
                            & (relabelled[:, 2] != relabelled[:, 0])]
    survivors = np.unique(relabelled)  # it compacts surviving vertices in input order
    assert np.array_equal(survivors[faces], relabelled)


def test_weld_positions():
    pos = np.array([[0, 0, 0], [1, 0, 0], [-0.0, 0, 0], [1, 0, 0], [0, 1, 0]], np.float32)
    ids, first = S.weld_positions(pos)
    assert ids.tolist() == [0, 1, 0, 1, 2] and first.tolist() == [0, 1, 4]


@settings(max_examples=15, deadline=None)
@given(
    st.lists(st.floats(0.1, 1.0), min_size=1, max_size=4).map(lambda f: sorted(f, reverse=True)),
    st.sampled_from(INSTALLED),
)
def test_random_chains(fractions, backend):
    pos, idx, _ = uv_sphere(rows=12, cols=20)
    fr = [1.0, *fractions]
    layout = S.vipm_lods(pos, idx, fr, options=S.SimplifyOptions(backend=backend))
    check_layout(layout, pos, idx, fr)
    check_seams_closed(layout, pos, idx)


def test_point_triangle_distance_matches_sampling():
    rng = np.random.default_rng(7)
    q, a, b, c = (rng.normal(size=(200, 3)) for _ in range(4))
    got = surface.point_triangle_distance(q, a, b, c)
    u, v = np.meshgrid(np.linspace(0, 1, 81), np.linspace(0, 1, 81))
    keep = u + v <= 1
    u, v = u[keep], v[keep]
    samples = a[:, None] + (b - a)[:, None] * u[None, :, None] + (c - a)[:, None] * v[None, :, None]
    sampled = np.linalg.norm(samples - q[:, None], axis=2).min(axis=1)
    assert (got <= sampled + 1e-9).all() and np.allclose(got, sampled, atol=0.05)


# -- welding and the shared budget -------------------------------------------------------------


def test_weld_vertices_merges_only_copies_in_every_column():
    pos = np.array([[0, 0, 0], [1, 0, 0], [0, 0, 0], [0, 0, 0], [1, 0, 0]], np.float32)
    uv = np.array([[0, 0], [1, 0], [0, 0], [0, 1], [1, 0]], np.float32)
    joints = np.array([[0, 1, 0, 0], [2, 0, 0, 0], [0, 1, 0, 0], [0, 1, 0, 0], [2, 0, 0, 1]],
                      np.uint8)
    ids, first = S.weld_vertices([pos, uv, joints])
    assert ids.tolist() == [0, 1, 0, 2, 3] and first.tolist() == [0, 1, 3, 4]
    assert S.weld_vertices([pos])[0].tolist() == [0, 1, 0, 0, 1]


@pytest.mark.parametrize("backend", BACKENDS)
def test_copies_weld_before_simplifying(backend):
    """An unindexed mesh (every corner its own vertex) simplifies like its indexed form, and
    the simplified LODs use one vertex per set of copies, an input vertex each."""
    pos, idx, uv = uv_sphere()
    flat = idx.astype(np.int64)  # unindexed: corner i is vertex i
    upos, uuv = pos[flat], uv[flat]
    ids, _ = S.weld_vertices([upos, uuv])
    opts = S.SimplifyOptions(backend=backend)
    welded = S.vipm_lods(upos, np.arange(len(flat)), FRACTIONS, options=opts, identical=ids)
    check_layout(welded, upos, np.arange(len(flat)), FRACTIONS)
    assert welded.prefix[0] == len(flat)  # LOD0 keeps the input as it is
    indexed = S.vipm_lods(pos, idx, FRACTIONS, options=opts)
    for k in range(1, len(FRACTIONS)):
        used = welded.order[: welded.prefix[k]]
        assert len(np.unique(ids[used])) == len(used)  # no two copies of one vertex
        assert welded.prefix[k] <= indexed.prefix[k] * 1.1 + 3
        assert welded.triangle_counts[k] == pytest.approx(indexed.triangle_counts[k], rel=0.05)
    plain = S.vipm_lods(upos, np.arange(len(flat)), FRACTIONS, options=opts)
    assert plain.prefix[1] > 2 * welded.prefix[1]  # unwelded, the copies stay


def test_identical_must_match_the_vertices():
    pos, idx = grid(8)
    with pytest.raises(ValueError, match="identical"):
        S.vipm_lods(pos, idx, FRACTIONS, identical=np.zeros(len(pos) - 1, np.int64))


@pytest.mark.skipif(not set(S.PREFERRED) & set(INSTALLED), reason="needs a meshoptimizer core")
def test_shared_budget_gives_the_detail_to_the_detailed_part():
    sphere_pos, sphere_idx, _ = uv_sphere(24, 32)
    flat_pos, flat_idx = grid(16)  # flat: it loses nothing visible down to two triangles
    parts = [(sphere_pos, sphere_idx), (flat_pos + np.float32(3.0), flat_idx)]
    budget = S.shared_budget(parts, [1.0, 0.5, 0.25])
    totals = np.array([len(sphere_idx) // 3, len(flat_idx) // 3])
    for k, fraction in ((1, 0.5), (2, 0.25)):
        shares = np.array([b[k] for b in budget])
        assert shares[0] > fraction > shares[1] >= S.BUDGET_FLOOR * fraction - 1e-9
        assert (shares * totals).sum() == pytest.approx(fraction * totals.sum(), rel=0.02)
        assert all(b[k] <= b[k - 1] for b in budget)
    assert S.shared_budget(parts[:1], [1.0, 0.5]) == [(1.0, 0.5)]
    fast = S.SimplifyOptions(backend="fast-simplification")
    assert S.shared_budget(parts, [1.0, 0.5], fast) == [(1.0, 0.5)] * 2


@pytest.mark.parametrize("backend", BACKENDS)
def test_regularized_simplification_keeps_the_invariants(backend):
    pos, idx, _ = uv_sphere()
    opts = S.SimplifyOptions(backend=backend, regularize=True)
    assert S.can_regularize(opts) == (backend == "almeshopt")
    layout = S.vipm_lods(pos, idx, FRACTIONS, options=opts)
    check_layout(layout, pos, idx, FRACTIONS)
    check_seams_closed(layout, pos, idx)


def test_the_simplify_extra_asks_for_almeshopt_only_where_it_has_wheels():
    """almeshopt has no source distribution: where no wheel fits, the extra must skip it."""
    tomllib = pytest.importorskip("tomllib")
    requirements = pytest.importorskip("packaging.requirements")
    pyproject = Path(__file__).resolve().parent.parent / "pyproject.toml"
    extras = tomllib.loads(pyproject.read_text())["project"]["optional-dependencies"]
    (spec,) = extras["simplify"]
    req = requirements.Requirement(spec)
    assert req.name == "almeshopt"
    wheels = [("3.11", "linux", "x86_64"), ("3.13", "linux", "x86_64"), ("3.12", "win32", "AMD64")]
    none = [("3.10", "linux", "x86_64"), ("3.12", "linux", "aarch64"), ("3.12", "darwin", "arm64"),
            ("3.12", "darwin", "x86_64"), ("3.12", "linux", "x86"), ("3.12", "win32", "ARM64")]
    for version, system, machine in wheels + none:
        env = {"python_version": version, "sys_platform": system, "platform_machine": machine}
        assert req.marker.evaluate(env) == ((version, system, machine) in wheels), env


@pytest.mark.parametrize("backend", [b for b in BACKENDS if b.values[0] in S.PREFERRED])
def test_kept_vertices_stay_in_their_lods(backend):
    """`keep` holds a position in the LOD it names (and so in every LOD before it), seams and
    nesting intact; without it the simplifier drops that position."""
    pos, idx, _ = uv_sphere()
    opts = S.SimplifyOptions(backend=backend)
    free = S.vipm_lods(pos, idx, FRACTIONS, options=opts)
    wid, _ = S.weld_positions(pos)
    used = np.unique(idx)
    dropped = used[~np.isin(wid[used], wid[free.order[free.indices[2]]])]
    held = dropped[::7][:4]
    keep = [np.zeros(0, np.int64), np.zeros(0, np.int64), held]
    layout = S.vipm_lods(pos, idx, FRACTIONS, options=opts, keep=keep)
    check_layout(layout, pos, idx, FRACTIONS)
    check_seams_closed(layout, pos, idx)
    for k in (1, 2):
        kept = wid[layout.order[layout.indices[k]]]
        assert np.isin(wid[held], kept).all()
    assert not np.isin(wid[held], wid[free.order[free.indices[2]]]).any()


@pytest.mark.parametrize("backend", BACKENDS)
def test_copies_can_merge_after_simplifying(backend):
    """With merge_copies_first off the copies simplify apart, yet each simplified LOD still
    uses one vertex per set of copies."""
    pos, idx, uv = uv_sphere()
    flat = idx.astype(np.int64)
    upos, uuv = pos[flat], uv[flat]
    ids, _ = S.weld_vertices([upos, uuv])
    opts = S.SimplifyOptions(backend=backend, merge_copies_first=False)
    layout = S.vipm_lods(upos, np.arange(len(flat)), FRACTIONS, options=opts, identical=ids)
    check_layout(layout, upos, np.arange(len(flat)), FRACTIONS)
    for k in range(1, len(FRACTIONS)):
        used = layout.order[: layout.prefix[k]]
        assert len(np.unique(ids[used])) == len(used)
