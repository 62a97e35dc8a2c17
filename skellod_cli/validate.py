"""`validate`: a skeleton linter for CI, collecting every finding of every file before reporting.

Each finding has a stable code (RULES), a severity, a message naming the joint, skin, primitive
or sidecar line, and a JSON pointer into the glTF where one exists. Files are checked one by
one and independently; a file that cannot be read at all is one `unreadable` finding and makes
the exit code 2. Severities follow one rule of thumb:

- error: the glTF-Validator rejects it and `skellod build` cannot repair it, or it breaks
  skinning, retargeting by name, the sidecar, or a target the user set;
- warning: `skellod build` repairs it, it deforms correctly but wastes or risks something, or it
  is a likely authoring mistake;
- info: nothing to check.

Renderers turn a Report into text (grouped by file), JSON, JUnit XML or GitHub annotations.
"""

from __future__ import annotations

import copy
import dataclasses
import difflib
import fnmatch
import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from skellod_cli import config as config_mod
from skellod_cli.config import Config, ValidateTargets
from skellod_cli.errors import (
    ConfigError,
    InputError,
    SkellodError,
    UnreadableConfig,
    Unsupported,
    UsageError,
)
from skellod_cli.gltf_io import Document, read, structure
from skellod_cli.gltf_io.influences import (
    influence_sets,
    read_joints,
    read_weights,
    skinned_primitives,
)
from skellod_cli.gltf_io.reader import SUFFIXES

ERROR, WARNING, INFO = "error", "warning", "info"
SEVERITIES = (ERROR, WARNING, INFO)
FORMATS = ("text", "json", "junit", "github")

# code -> (severity, what it means). The order is the order the checks run in.
RULES: dict[str, tuple[str, str]] = {
    "unreadable": (ERROR, "the file cannot be read as glTF 2.0 at all (exit code 2)"),
    "no-files": (ERROR, "a folder given on the command line holds no .gltf, .glb or .vrm file"),
    "no-skins": (INFO, "the file has no skins, so the skeleton rules do not apply"),
    "hierarchy-cycle": (ERROR, "nodes form a cycle (a node is its own ancestor or its own child)"),
    "hierarchy-two-parents": (ERROR, "a node is listed as a child of two nodes"),
    "joint-duplicate": (ERROR, "a skin lists the same node twice in its joints"),
    "ibm-count": (ERROR, "a skin has fewer inverse bind matrices than joints"),
    "ibm-not-affine": (ERROR, "an inverse bind matrix's last row is not (0, 0, 0, 1)"),
    "ibm-not-invertible": (ERROR, "an inverse bind matrix is singular or holds NaN/infinity"),
    "no-common-root": (ERROR, "a skin's joints do not share a common root node"),
    "skeleton-not-common-ancestor": (ERROR, "skin.skeleton is not an ancestor (or self) of every "
                                            "joint of the skin"),
    "joint-name-duplicate": (ERROR, "two joints have the same name, which breaks retargeting and "
                                    "sidecar rules by name"),
    "joint-unnamed": (WARNING, "joints without a name (sidecars must use `#<node>`; retargeting "
                               "by name cannot find them)"),
    "skin-attributes-invalid": (ERROR, "JOINTS_n/WEIGHTS_n are not VEC4, use a component type "
                                       "glTF does not allow, or differ in count from POSITION"),
    "joints-out-of-range": (ERROR, "a JOINTS_n index is not smaller than the skin's joint count"),
    "weights-negative": (ERROR, "a vertex has a negative weight (or NaN or infinity)"),
    "weights-not-normalized": (WARNING, "a vertex's weights do not sum to 1 (build renormalizes)"),
    "weights-duplicate-joint": (WARNING, "a vertex has the same joint in two slots with weight "
                                         "(build merges them)"),
    "joint-unweighted": (WARNING, "a joint with no weight, no weighted descendant joint and no "
                                  "rigid mesh under it"),
    "bones-over-target": (ERROR, "a skin has more joints than the max_bones target"),
    "influences-over-target": (ERROR, "vertices with more influences than the max_influences "
                                      "target"),
    "depth-over-target": (ERROR, "joints deeper than the max_depth target (a root is depth 1)"),
    "sidecar-invalid": (ERROR, "the sidecar YAML has a problem (each with its line)"),
    "sidecar-unmatched-name": (ERROR, "a sidecar name or pattern matches no joint (closest names "
                                      "suggested)"),
    "sidecar-uncovered-joint": (ERROR, "a joint gets no importance and the sidecar has no "
                                       "default_importance"),
    "importance-inversion": (WARNING, "a joint is more important than its parent, which pulls "
                                      "the parent (and maybe more) into LODs"),
    "mirror-split": (WARNING, "the sidecar gives the two sides of a mirror pair different "
                              "importance, so a cut can keep one side only"),
    "lod-bones-out-of-range": (ERROR, "a LOD's bone count exceeds the skeleton, or its importance "
                                      "threshold selects no joint"),
    "lod-not-decreasing": (WARNING, "a LOD keeps as many bones as the LOD before it, or more"),
    "lod-threshold-tie": (WARNING, "a LOD cut falls between joints of equal effective importance, "
                                   "so no importance threshold selects exactly that LOD"),
    "anim-times-not-increasing": (ERROR, "an animation sampler's key times are not strictly "
                                         "increasing (or not finite)"),
    "anim-rotation-not-unit": (ERROR, "an animation rotation key is not a unit quaternion"),
    "anim-target-missing": (ERROR, "an animation channel targets a node that does not exist"),
}

HIERARCHY_RULES = ("hierarchy-cycle", "hierarchy-two-parents")
SKELETON_RULES = ("joint-duplicate", "ibm-count",
                  "ibm-not-affine", "ibm-not-invertible", "no-common-root",
                  "skeleton-not-common-ancestor", "joint-name-duplicate", "joint-unnamed",
                  "skin-attributes-invalid", "joints-out-of-range", "weights-negative", "weights-not-normalized",
                  "weights-duplicate-joint", "joint-unweighted")
ANIMATION_RULES = ("anim-times-not-increasing", "anim-rotation-not-unit", "anim-target-missing")

# Tolerances: float32 exports carry ~1e-7 relative noise; quantized rotations much more.
AFFINE_TOLERANCE = 1e-5
SINGULAR_RATIO = 1e-6     # smallest / largest singular value of the 3x3 part
UNIT_TOLERANCE = 1e-3     # |length - 1| of a float rotation key
LISTED = 5                # names listed in one message before "and N more"


@dataclass(frozen=True)
class Profile:
    """Named limits for a class of runtime; every limit is a budget a target platform imposes."""

    max_bones: int
    max_influences: int
    max_depth: int
    description: str


PROFILES: dict[str, Profile] = {
    "mobile": Profile(64, 4, 32, "OpenGL ES / Vulkan on phones: 4 influences (one JOINTS_0 set), "
                                 "64 joints per skin so the palette fits a uniform buffer, "
                                 "joint chains at most 32 deep"),
    "webgl": Profile(128, 4, 32, "three.js and Babylon.js skin with one set of 4 influences; "
                                 "128 joints per skin keeps the per-frame bone texture upload and "
                                 "CPU update small; chains at most 32 deep"),
    "desktop": Profile(256, 8, 64, "desktop engines: 8 influences (two sets), 256 joints per skin "
                                   "(8-bit joint indices), chains at most 64 deep"),
}


@dataclass(frozen=True)
class ValidateOptions:
    importance: Path | None = None     # sidecar for every file; default `<stem>.skellod.yaml` beside each
    max_bones: int | None = None       # joints per skin; beats the sidecar's validate: and the profile
    max_influences: int | None = None  # distinct weighted joints per vertex
    max_depth: int | None = None       # joints on the path from a root, the root counting 1
    profile: str | None = None         # a name in PROFILES; beats the sidecar's validate.profile
    strict: bool = False               # warnings become errors (severity and exit code)
    ignore: tuple[str, ...] = ()       # codes left out of the report entirely
    resource_root: Path | None = None  # folder URIs may resolve into; default each file's folder


VALIDATE_DEFAULTS = ValidateOptions()


@dataclass(frozen=True)
class Finding:
    """One problem. `file` is the asset as given; `pointer` a JSON pointer into its glTF JSON;
    `line` a line of the sidecar, which is then named in `sidecar`."""

    file: str
    code: str
    severity: str
    message: str
    pointer: str | None = None
    line: int | None = None
    sidecar: str | None = None

    def as_json(self) -> dict:
        return {"file": self.file, "code": self.code, "severity": self.severity,
                "message": self.message, "pointer": self.pointer}


@dataclass(frozen=True)
class FileResult:
    """What happened to one input: the rules that ran on it (JUnit test cases)."""

    file: str
    readable: bool
    rules: tuple[str, ...]
    folder: bool = False


@dataclass
class Report:
    findings: list[Finding]
    results: list[FileResult]
    ignored: tuple[str, ...] = ()

    @property
    def files(self) -> list[str]:
        """Every file checked, readable or not, in the order checked."""
        return [r.file for r in self.results if not r.folder]

    @property
    def summary(self) -> dict:
        counts = {s: 0 for s in SEVERITIES}
        by_code: dict[str, int] = {}
        for f in self.findings:
            counts[f.severity] += 1
            by_code[f.code] = by_code.get(f.code, 0) + 1
        return {
            "files": len(self.files),
            "errors": counts[ERROR],
            "warnings": counts[WARNING],
            "info": counts[INFO],
            "unreadable": sum(1 for r in self.results if not r.readable),
            "codes": dict(sorted(by_code.items())),
            "exit_code": self.exit_code,
        }

    @property
    def exit_code(self) -> int:
        """2 when any input could not be read at all, else 1 when any error, else 0."""
        if any(not r.readable for r in self.results):
            return 2
        return 1 if any(f.severity == ERROR for f in self.findings) else 0


def split_codes(text: str | None) -> tuple[str, ...]:
    """`"a,b, c"` -> ("a", "b", "c"), as --ignore takes them."""
    return tuple(c.strip() for c in (text or "").split(",") if c.strip())


# --- running ----------------------------------------------------------------------------------


def run(paths: list[Path], options: ValidateOptions = VALIDATE_DEFAULTS) -> Report:
    """Validate every file in `paths` (folders searched recursively for .gltf, .glb, .vrm).

    Raises UsageError (exit 2) before any work for options that cannot be honoured: an unknown
    profile or code, a non-positive target, a sidecar given that does not exist.
    """
    _check_options(options)
    findings: list[Finding] = []
    results: list[FileResult] = []
    seen: set[Path] = set()
    for given in paths:
        given = Path(given)
        if given.is_dir():
            found = sorted(p for p in given.rglob("*") if p.suffix.lower() in SUFFIXES and p.is_file())
            if not found:
                findings.append(_finding(str(given), "no-files", f"folder {given} holds no .gltf, "
                                         ".glb or .vrm file"))
                results.append(FileResult(str(given), True, ("no-files",), folder=True))
            targets = found
        else:
            targets = [given]
        for path in targets:
            key = path.resolve()
            if key in seen:
                continue
            seen.add(key)
            checker = _FileCheck(path, options)
            checker.run()
            findings.extend(checker.findings)
            # Every code with a finding is a rule that ran, so JUnit shows each finding.
            checker.mark(*(f.code for f in checker.findings))
            results.append(FileResult(checker.label, checker.readable, tuple(checker.ran)))
    findings = [f for f in findings if f.code not in options.ignore]
    if options.strict:
        findings = [dataclasses.replace(f, severity=ERROR) if f.severity == WARNING else f
                    for f in findings]
    return Report(findings=findings, results=results, ignored=tuple(options.ignore))


def _check_options(options: ValidateOptions) -> None:
    if options.profile is not None and options.profile not in PROFILES:
        raise UsageError(f"unknown profile '{options.profile}'; choose one of "
                         f"{', '.join(PROFILES)}{_did_you_mean(options.profile, PROFILES)}")
    for name in ("max_bones", "max_influences", "max_depth"):
        value = getattr(options, name)
        if value is not None and (not isinstance(value, int) or value < 1):
            raise UsageError(f"--{name.replace('_', '-')} must be a positive integer, not {value!r}")
    for code in options.ignore:
        if code not in RULES:
            raise UsageError(f"unknown code '{code}' in --ignore{_did_you_mean(code, RULES)}",
                             hint="the README lists every code")
        if code == "unreadable":
            raise UsageError("'unreadable' cannot be ignored: nothing else can be checked in such "
                             "a file")
    if options.importance is not None and not Path(options.importance).is_file():
        raise UsageError(f"sidecar {options.importance} not found")


def _finding(file: str, code: str, message: str, pointer: str | None = None,
             line: int | None = None, sidecar: str | None = None) -> Finding:
    return Finding(file=file, code=code, severity=RULES[code][0], message=message,
                   pointer=pointer, line=line, sidecar=sidecar)


class _FileCheck:
    """The checks of one file, run as a flat list of stages; each stage adds its rules to `ran`."""

    def __init__(self, path: Path, options: ValidateOptions):
        self.path = path
        self.label = str(path)
        self.options = options
        self.findings: list[Finding] = []
        self.ran: list[str] = ["unreadable"]
        self.readable = True
        self.doc: Document | None = None
        self.gltf: dict = {}

    def add(self, code: str, message: str, pointer: str | None = None, line: int | None = None,
            sidecar: str | None = None) -> None:
        self.findings.append(_finding(self.label, code, message, pointer, line, sidecar))

    def mark(self, *codes: str) -> None:
        self.ran.extend(c for c in codes if c not in self.ran)

    def run(self) -> None:
        try:
            self.doc, self.gltf, patched = _read(self.path, self.options.resource_root)
        except SkellodError as exc:
            self.unreadable(exc)
            return
        try:
            self.stages(patched)
        except SkellodError as exc:  # data that only decoding reveals, e.g. a bad sparse accessor
            self.unreadable(exc)

    def unreadable(self, exc: SkellodError) -> None:
        hint = f" (hint: {exc.hint})" if exc.hint else ""
        self.add("unreadable", f"{exc.message}{hint}")
        self.readable = False

    def stages(self, patched: list[tuple[str, str, str]]) -> None:
        from skellod_cli import skeleton as skeleton_mod

        for code, message, pointer in patched:
            self.add(code, message, pointer)
        config, sidecar = self.sidecar()
        targets = self.targets(config, sidecar)
        self.mark(*HIERARCHY_RULES)
        fixed = self.hierarchy()
        if self.gltf.get("skins"):
            self.mark(*SKELETON_RULES)
            fixed = self.skins(fixed)
            sk = skeleton_mod.from_gltf(fixed, self.doc.name)
            self.names(sk)
            stats = self.vertices(sk)
            if stats["complete"]:  # unread weights would make their joints look unweighted
                self.unweighted(sk, stats["totals"])
            self.target_checks(sk, stats, targets)
            if config is not None and config.path is not None:
                self.importance(config, sidecar, sk)
        else:
            self.mark("no-skins")
            self.add("no-skins", "has no skins; the skeleton rules do not apply")
        self.mark(*ANIMATION_RULES)
        self.animations()

    def decoded(self, index: int, code: str, where: str, pointer: str) -> np.ndarray | None:
        """Accessor `index` as floats, or None after reporting under `code` the values the
        reader refuses to decode (NaN or infinity where they must be finite)."""
        try:
            return self.doc.floats(index)
        except Unsupported:
            raise
        except InputError as exc:
            self.add(code, f"{where}: {exc.message}", pointer)
            return None

    # (1) The sidecar and the targets.

    def sidecar(self) -> tuple[Config | None, Path | None]:
        """The sidecar's Config (DEFAULT when there is none), or None when it is invalid."""
        path = self.options.importance
        if path is None:
            candidate = config_mod.sidecar_for(self.path)
            path = candidate if candidate.is_file() else None
        if path is None:
            return config_mod.DEFAULT, None
        path = Path(path)
        self.mark("sidecar-invalid")
        try:
            return config_mod.load(path), path
        except UnreadableConfig:
            raise  # a sidecar refused as a whole makes the file unreadable (exit 2)
        except ConfigError as exc:
            for line, text in exc.problems:
                self.add("sidecar-invalid", f"{_at(path, line)}: {text}", line=line,
                         sidecar=str(path))
            return None, path

    def targets(self, config: Config | None, sidecar: Path | None) -> dict[str, tuple[int, str]]:
        """Each target as (value, where it came from): options beat the sidecar beat the profile."""
        side = config.validate if config is not None else ValidateTargets()
        name, source = self.options.profile, "--profile"
        if name is None and side.profile is not None:
            name, source = side.profile, f"{sidecar.name} validate.profile"
            if name not in PROFILES:
                line = _yaml_line(sidecar, ("validate", "profile"))
                self.add("sidecar-invalid", f"{_at(sidecar, line)}: unknown profile '{name}'; "
                         f"choose one of {', '.join(PROFILES)}{_did_you_mean(name, PROFILES)}",
                         line=line, sidecar=str(sidecar))
                name = None
        out: dict[str, tuple[int, str]] = {}
        for key in ("max_bones", "max_influences", "max_depth"):
            if getattr(self.options, key) is not None:
                out[key] = (getattr(self.options, key), f"--{key.replace('_', '-')}")
            elif getattr(side, key) is not None:
                out[key] = (getattr(side, key), f"{sidecar.name} validate.{key}")
            elif name is not None:
                out[key] = (getattr(PROFILES[name], key), f"profile '{name}' via {source}")
        return out

    # (2) The node graph: cycles and double parents, repaired in a copy so the rest can run.

    def hierarchy(self) -> dict:
        nodes = self.gltf.get("nodes", [])
        parent = [-1] * len(nodes)
        dropped: set[tuple[int, int]] = set()  # (node, slot in its children) left out of the copy
        for i, node in enumerate(nodes):
            for k, c in enumerate(node.get("children", [])):
                if c == i:
                    self.add("hierarchy-cycle", f"{_node(self.gltf, i)} lists itself as a child",
                             _ptr("nodes", i, "children", k))
                    dropped.add((i, k))
                elif parent[c] == i:
                    self.add("hierarchy-two-parents", f"{_node(self.gltf, i)} lists "
                             f"{_node(self.gltf, c)} twice as a child",
                             _ptr("nodes", i, "children", k))
                    dropped.add((i, k))
                elif parent[c] != -1:
                    self.add("hierarchy-two-parents", f"{_node(self.gltf, c)} is a child of both "
                             f"{_node(self.gltf, parent[c])} and {_node(self.gltf, i)}",
                             _ptr("nodes", i, "children", k))
                    dropped.add((i, k))
                else:
                    parent[c] = i
        for loop in structure.cycles(parent):
            n = loop[0]  # the parent of loop[-1]: its `children` entry closes the loop
            shown = " -> ".join(_node(self.gltf, x) for x in [*reversed(loop), loop[-1]])
            k = next(k for k, c in enumerate(nodes[n]["children"])
                     if c == loop[-1] and (n, k) not in dropped)
            self.add("hierarchy-cycle", f"nodes form a cycle: {shown}",
                     _ptr("nodes", n, "children", k))
            dropped.add((n, k))
        if not dropped:
            return self.gltf
        fixed = dict(self.gltf)
        fixed["nodes"] = [dict(node, children=[c for k, c in enumerate(node.get("children", []))
                                               if (i, k) not in dropped])
                          for i, node in enumerate(nodes)]
        return fixed

    # (3) Skins: joint lists, inverse bind matrices, roots.

    def skins(self, fixed: dict) -> dict:
        from skellod_cli.skeleton import node_parents

        gltf = self.gltf
        parents = node_parents(fixed)
        deduped = []
        for s, skin in enumerate(gltf["skins"]):
            joints = skin["joints"]
            first: dict[int, int] = {}
            for k, j in enumerate(joints):
                if j in first:
                    self.add("joint-duplicate", f"{_skin(gltf, s)} lists {_node(gltf, j)} twice "
                             f"in its joints (entries {first[j]} and {k})",
                             _ptr("skins", s, "joints", k))
                else:
                    first[j] = k
            deduped.append(dict(skin, joints=list(first)))
            if skin.get("inverseBindMatrices") is not None:  # null counts as absent, as in the reader
                self.inverse_bind_matrices(s, skin)
            self.roots(s, skin, list(first), parents)
        return dict(fixed, skins=deduped)

    def inverse_bind_matrices(self, s: int, skin: dict) -> None:
        gltf, joints = self.gltf, skin["joints"]
        acc = skin["inverseBindMatrices"]
        where = f"{_skin(gltf, s)} (accessor {acc})"
        values = self.decoded(acc, "ibm-not-invertible", where, _ptr("skins", s, "inverseBindMatrices"))
        if values is None:
            return
        # Column-major storage: element (r, c) is flat[4c + r], so transposing gives rows.
        m = np.asarray(values[:len(joints)]).reshape(-1, 4, 4).transpose(0, 2, 1)
        finite = np.isfinite(m).all(axis=(1, 2))
        last = np.where(finite[:, None], m[:, 3, :], 0.0)
        not_affine = finite & (np.abs(last - [0.0, 0.0, 0.0, 1.0]).max(axis=1) > AFFINE_TOLERANCE)
        linear = np.where(finite[:, None, None], m[:, :3, :3], np.eye(3))
        sv = np.linalg.svd(linear, compute_uv=False)
        singular = ~finite | (sv[:, 0] == 0) | (sv[:, -1] <= SINGULAR_RATIO * sv[:, 0])
        if not_affine.any():
            k = int(np.flatnonzero(not_affine)[0])
            row = ", ".join(f"{x:g}" for x in m[k, 3])
            self.add("ibm-not-affine", f"{where}: {int(not_affine.sum())} inverse bind matrices are "
                     f"not affine, for {_list_nodes(gltf, [joints[i] for i in np.flatnonzero(not_affine)])}; "
                     f"the last row of the first is ({row}), not (0, 0, 0, 1)",
                     _ptr("skins", s, "inverseBindMatrices"))
        if singular.any():
            bad = np.flatnonzero(singular)
            self.add("ibm-not-invertible", f"{where}: {len(bad)} inverse bind matrices are singular "
                     f"or not finite, for {_list_nodes(gltf, [joints[i] for i in bad])}",
                     _ptr("skins", s, "inverseBindMatrices"))

    def roots(self, s: int, skin: dict, joints: list[int], parents: np.ndarray) -> None:
        gltf = self.gltf
        chains = {j: _chain(j, parents) for j in joints}  # self first, scene root last
        tops = sorted({chain[-1] for chain in chains.values()})
        if len(tops) > 1:
            self.add("no-common-root", f"{_skin(gltf, s)}: its {len(joints)} joints have no common "
                     f"root; they hang under {len(tops)} separate root nodes: "
                     f"{_list_nodes(gltf, tops)}; only a change of the hierarchy can repair this",
                     _ptr("skins", s, "joints"))
        if "skeleton" in skin:
            root = skin["skeleton"]
            outside = [j for j in joints if root not in chains[j]]
            if outside:
                self.add("skeleton-not-common-ancestor", f"{_skin(gltf, s)}: skeleton "
                         f"{_node(gltf, root)} is not an ancestor of {len(outside)} of its joints: "
                         f"{_list_nodes(gltf, outside)}", _ptr("skins", s, "skeleton"))

    # (4) Names.

    def names(self, sk) -> None:
        gltf = self.gltf
        by_name: dict[str, list[int]] = {}
        unnamed = []
        for node in sk.nodes:
            name = gltf["nodes"][int(node)].get("name")
            if isinstance(name, str) and name:
                by_name.setdefault(name, []).append(int(node))
            else:
                unnamed.append(int(node))
        for name, nodes in by_name.items():
            if len(nodes) > 1:
                self.add("joint-name-duplicate", f"{len(nodes)} joints are named '{name}': nodes "
                         f"{', '.join(map(str, nodes))}; retargeting by name and sidecar rules "
                         "cannot tell them apart", _ptr("nodes", nodes[1], "name"))
        if unnamed:
            self.add("joint-unnamed", f"{len(unnamed)} joint(s) have no name: "
                     f"{_list_nodes(gltf, unnamed)}; sidecars must address them as '#<node>' and "
                     "retargeting by name cannot find them", _ptr("nodes", unnamed[0]))

    # (5) Vertices, vectorized per primitive.

    def vertices(self, sk) -> dict:
        """Weight checks; returns per-joint weight totals (J,) and influence counts per primitive."""
        from skellod_cli.ops import reduce as reduce_mod

        gltf, doc = self.gltf, self.doc
        position = {int(n): i for i, n in enumerate(sk.nodes)}
        entry_joint = [np.array([position[j] for j in skin["joints"]], np.int64)
                       for skin in gltf["skins"]]
        totals = np.zeros(len(sk))
        influence: list[tuple[int, int, np.ndarray]] = []
        seen: set[tuple[int, int]] = set()
        complete = True  # every skinned primitive's weights were read
        for m, mesh in enumerate(gltf.get("meshes", [])):
            for p, prim in enumerate(mesh["primitives"]):
                attrs = prim.get("attributes", {})
                if influence_sets(attrs) == 0 and any(
                        k.startswith(("JOINTS_", "WEIGHTS_")) for k in attrs):
                    self.skin_attributes(m, p, attrs, 0, False)  # reports the unpaired set
                    seen.add((m, p))
        for m, p, s, sets in skinned_primitives(gltf):
            attrs = gltf["meshes"][m]["primitives"][p]["attributes"]
            if not self.skin_attributes(m, p, attrs, sets, (m, p) in seen):
                seen.add((m, p))
                complete = False
                continue
            joints, w = read_joints(doc, attrs, sets), read_weights(doc, attrs, sets)
            where = _prim(gltf, m, p)
            count = len(entry_joint[s])
            # (a) Indices past the skin's joints: a GPU reads garbage (NaN * 0 is still NaN).
            oor = joints >= count
            if oor.any():
                rows = oor.any(axis=1)
                weighted = int((oor & (w > 0)).any(axis=1).sum())
                self.add("joints-out-of-range", f"{where}: {int(rows.sum())} vertices use JOINTS "
                         f"indices up to {int(joints[oor].max())}, but {_skin(gltf, s)} has "
                         f"{count} joints ({weighted} of these vertices give them weight)",
                         _ptr("meshes", m, "primitives", p, "attributes", "JOINTS_0"))
            ok = ~oor & (w > 0)
            totals += np.bincount(entry_joint[s][joints[ok]], w[ok], minlength=len(sk))
            if (m, p) in seen:  # weights do not depend on the skin; check each primitive once
                continue
            seen.add((m, p))
            v = len(w)
            # (b) Negative weights, and NaN or infinity, which no sum check would catch.
            finite = np.isfinite(w)
            neg = ((w < 0) | ~finite).any(axis=1)
            if neg.any():
                lowest = float(np.min(w, where=finite, initial=0.0))
                nonfinite = int((~finite).any(axis=1).sum())
                detail = f"down to {lowest:.6g}" + (f"; {nonfinite} with NaN or infinity"
                                                    if nonfinite else "")
                self.add("weights-negative", f"{where}: {int(neg.sum())} of {v} vertices have "
                         f"negative weights ({detail})",
                         _ptr("meshes", m, "primitives", p, "attributes", "WEIGHTS_0"))
            # (c) Sums, with the stored type's own tolerance (exact for normalized integers).
            ctypes = {gltf["accessors"][attrs[f"WEIGHTS_{i}"]]["componentType"] for i in range(sets)}
            if len(ctypes) == 1 and next(iter(ctypes)) in reduce_mod.UNITS:
                raw = read_weights(doc, attrs, sets, stored=True)
                off_count = reduce_mod.not_normalized(raw, next(iter(ctypes)))
            else:
                off_count = reduce_mod.not_normalized(w, 5126)
            if off_count:
                sums = w.sum(axis=1)
                off = np.abs(sums - 1.0) > 2e-7 * w.shape[1] + 1e-6
                empty = int((sums <= 0).sum())
                span = f"sums {float(sums[off].min()):.6g} to {float(sums[off].max()):.6g}" \
                    if off.any() else "sums off by one unit of the stored type"
                extra = f"; {empty} have no weight at all" if empty else ""
                self.add("weights-not-normalized", f"{where}: {off_count} of {v} vertices have "
                         f"weights that do not sum to 1 ({span}{extra}); skellod build "
                         "renormalizes them", _ptr("meshes", m, "primitives", p, "attributes",
                                                   "WEIGHTS_0"))
            # (d) Same joint twice with weight; distinct negative fillers never compare equal.
            filler = -1 - np.arange(joints.shape[1])
            masked = np.sort(np.where(w > 0, joints, filler), axis=1)
            dup = (masked[:, 1:] == masked[:, :-1]).any(axis=1)
            if dup.any():
                self.add("weights-duplicate-joint", f"{where}: {int(dup.sum())} of {v} vertices "
                         "name the same joint in two slots with weight; skellod build merges them",
                         _ptr("meshes", m, "primitives", p, "attributes", "JOINTS_0"))
            # (e) Influences: distinct joints with weight per vertex.
            srt = np.sort(np.where(w > 0, joints, -1), axis=1)
            fresh = np.ones_like(srt, bool)
            fresh[:, 1:] = srt[:, 1:] != srt[:, :-1]
            influence.append((m, p, ((srt >= 0) & fresh).sum(axis=1)))
        return {"totals": totals, "influence": influence, "complete": complete}

    def skin_attributes(self, m: int, p: int, attrs: dict, sets: int, reported: bool) -> bool:
        """Whether the influence accessors can be read as (v, 4*sets) arrays at all."""
        accessors = self.gltf["accessors"]
        problems = []
        counts = {}
        for i in range(sets):
            for kind, allowed in _INFLUENCE_FORMATS.items():
                a = attrs[f"{kind}_{i}"]
                if not _is_index(a, len(accessors)):  # only a salvaged read lets this through
                    problems.append(f"{kind}_{i} refers to accessor {a!r}, which does not exist")
                    continue
                acc = accessors[a]
                counts[f"{kind}_{i}"] = acc["count"]
                if acc["type"] != "VEC4":
                    problems.append(f"{kind}_{i} is {acc['type']}, not VEC4")
                elif (acc["componentType"], bool(acc.get("normalized", False))) not in allowed:
                    problems.append(f"{kind}_{i} has component type {acc['componentType']}"
                                    f"{' (normalized)' if acc.get('normalized') else ''}, which "
                                    f"glTF does not allow for {kind}")
        # a JOINTS_n without its WEIGHTS_n (or the other way round) is a set glTF cannot pair
        for name in attrs:
            kind, _, n = name.partition("_")
            if kind in ("JOINTS", "WEIGHTS") and n.isdigit() and int(n) >= sets:
                other = "WEIGHTS" if kind == "JOINTS" else "JOINTS"
                if f"{other}_{n}" not in attrs:
                    problems.append(f"{name} has no {other}_{n}")
        if "POSITION" in attrs:
            counts["POSITION"] = accessors[attrs["POSITION"]]["count"]
        if len(set(counts.values())) > 1:
            problems.append("counts differ: " + ", ".join(f"{k} {v}" for k, v in counts.items()))
        if problems and not reported:
            self.add("skin-attributes-invalid", f"{_prim(self.gltf, m, p)}: {'; '.join(problems)}; "
                     "its weights were not checked", _ptr("meshes", m, "primitives", p, "attributes"))
        return not problems

    # (6) Joints that move nothing.

    def unweighted(self, sk, totals: np.ndarray) -> None:
        from skellod_cli.ops.weights import subtree_totals

        gltf = self.gltf
        # A rigid (unskinned) mesh below a joint is moved by it: not a stray joint.
        carries = np.zeros(len(gltf.get("nodes", [])), bool)
        for n, node in enumerate(gltf.get("nodes", [])):
            if "mesh" in node and "skin" not in node:
                x, steps = n, 0
                while x != -1 and not carries[x] and steps <= len(carries):
                    carries[x] = True
                    x, steps = int(sk.node_parents[x]), steps + 1
        dead = (subtree_totals(totals, sk.parents) <= 0) & ~carries[sk.nodes]
        top = np.full(len(sk), -1, np.int64)
        below: dict[int, list[int]] = {}
        for j in range(len(sk)):  # parents-first: a dead joint's top is known before it
            if not dead[j]:
                continue
            p = sk.parents[j]
            top[j] = top[p] if p >= 0 and dead[p] else j
            if top[j] != j:
                below.setdefault(int(top[j]), []).append(int(sk.nodes[j]))
        for j in np.flatnonzero(top == np.arange(len(sk))):
            node = int(sk.nodes[j])
            more = below.get(int(j), [])
            tail = f" (nor do its {len(more)} descendant joints: {_list_nodes(gltf, more)})" \
                if more else ""
            self.add("joint-unweighted", f"joint {_node(gltf, node)} carries no skin weight, has no "
                     f"weighted descendant and no mesh under it{tail}; remove it or --ignore "
                     "joint-unweighted if it is an attachment socket", _ptr("nodes", node))

    # (7) Targets.

    def target_checks(self, sk, stats: dict, targets: dict[str, tuple[int, str]]) -> None:
        gltf = self.gltf
        if "max_bones" in targets:
            self.mark("bones-over-target")
            limit, source = targets["max_bones"]
            for s, skin in enumerate(gltf["skins"]):
                if len(skin["joints"]) > limit:
                    self.add("bones-over-target", f"{_skin(gltf, s)} has {len(skin['joints'])} "
                             f"joints, more than the target of {limit} ({source}); a LOD with "
                             f"`bones: {limit}` or splitting the skin fits it",
                             _ptr("skins", s, "joints"))
        if "max_influences" in targets:
            self.mark("influences-over-target")
            limit, source = targets["max_influences"]
            for m, p, counts in stats["influence"]:
                over = counts > limit
                if over.any():
                    self.add("influences-over-target", f"{_prim(gltf, m, p)}: {int(over.sum())} of "
                             f"{len(counts)} vertices have more than {limit} influences (up to "
                             f"{int(counts.max())}; target from {source})",
                             _ptr("meshes", m, "primitives", p))
        if "max_depth" in targets:
            self.mark("depth-over-target")
            limit, source = targets["max_depth"]
            depth = sk.depth + 1
            over = depth > limit
            if over.any():
                deepest = int(np.argmax(depth))
                self.add("depth-over-target", f"{int(over.sum())} joint(s) are deeper than the target "
                         f"of {limit} ({source}); the deepest, {_node(gltf, int(sk.nodes[deepest]))}, "
                         f"is at depth {int(depth[deepest])}", _ptr("nodes", int(sk.nodes[deepest])))

    # (8) The sidecar against the skeleton: names, coverage, inversions, LODs.

    def importance(self, config: Config, sidecar: Path, sk) -> None:
        from skellod_cli.ops import importance as importance_mod
        from skellod_cli.ops import order as order_mod
        from skellod_cli.sidecar import resolve_importance

        self.mark("sidecar-unmatched-name", "sidecar-uncovered-joint", "importance-inversion")
        gltf, side = self.gltf, str(sidecar)
        try:
            values = resolve_importance(config, sk)
        except ConfigError as exc:
            for line, text in exc.problems:
                if line is not None:  # lineless problems are the uncovered joints, listed below
                    self.add("sidecar-unmatched-name", f"{_at(sidecar, line)}: {text}", line=line,
                             sidecar=side)
            tokens = set(sk.names) | {f"#{int(n)}" for n in sk.nodes}
            rules = tuple(r for r in config.rules if (
                any(fnmatch.fnmatchcase(n, r.key) for n in sk.names) if r.is_pattern else r.key in tokens))
            default = config.default_importance if config.default_importance is not None else math.nan
            values = resolve_importance(dataclasses.replace(config, rules=rules,
                                                            default_importance=default), sk)
        missing = np.isnan(values)
        for j in np.flatnonzero(missing):
            self.add("sidecar-uncovered-joint", f"joint {_node(gltf, int(sk.nodes[j]))} gets no "
                     f"importance from {sidecar.name}, which has no default_importance",
                     _ptr("nodes", int(sk.nodes[j])), sidecar=side)
        complete = not missing.any()
        order = None
        if complete:
            effective = importance_mod.effective(values, sk.parents)
            pairs = self.mirror_split(effective, sk, sidecar)
            order = order_mod.sort(effective, sk.parents, pairs)
        lods = self.lods(config, sidecar, sk, order) if config.lods else []
        rule_lines = _rule_lines(config, sk)
        for c in range(len(sk)):
            p = sk.parents[c]
            if p < 0 or not values[c] > values[p]:
                continue
            ancestors = []
            while p >= 0:
                ancestors.append(p)
                p = sk.parents[p]
            effects = []
            for label, threshold in lods:
                forced = 0 if values[c] < threshold else sum(values[a] < threshold for a in ancestors)
                effects.append(f"{forced} into {label}")
            child, parent = int(sk.nodes[c]), int(sk.nodes[sk.parents[c]])
            lod_text = (f"; it forces {', '.join(effects)}: joints kept though their own "
                        "importance is below that LOD's threshold") if effects else ""
            self.add("importance-inversion", f"joint {_node(gltf, child, f'importance {values[c]:g}')} "
                     f"is more important than its parent "
                     f"{_node(gltf, parent, f'importance {values[sk.parents[c]]:g}')}: effective "
                     f"importance keeps the parent, and every ancestor below {values[c]:g}, as long "
                     f"as the child{lod_text}",
                     _ptr("nodes", child), line=rule_lines[c], sidecar=side)

    def mirror_split(self, effective: np.ndarray, sk, sidecar: Path) -> np.ndarray:
        """Warns for each mirror pair whose sides differ in effective importance; the pairs."""
        from skellod_cli.character import mirror_pairs
        from skellod_cli.ops import mirror

        self.mark("mirror-split")
        try:
            pairs = mirror_pairs(self.doc, sk)
        except SkellodError:  # unreadable inverse bind matrices are reported by their own rule
            return np.zeros((0, 2), np.int64)
        for a, b in mirror.split_pairs(pairs, effective):
            self.add("mirror-split", f"{sidecar.name}: mirror pair {_node(self.gltf, int(sk.nodes[a]))} "
                     f"and {_node(self.gltf, int(sk.nodes[b]))} have effective importance "
                     f"{effective[a]:g} and {effective[b]:g}; a bone-count cut between them "
                     "rounds down past both, so give them the same value",
                     _ptr("nodes", int(sk.nodes[a])), sidecar=str(sidecar))
        return pairs

    def lods(self, config: Config, sidecar: Path, sk, order) -> list[tuple[str, float]]:
        """LOD checks; returns (label, importance threshold) per LOD whose threshold is known."""
        from skellod_cli.ops import order as order_mod

        self.mark("lod-bones-out-of-range", "lod-not-decreasing")
        if order is not None:
            self.mark("lod-threshold-tie")
        side, n = str(sidecar), len(sk)
        counts: list[int | None] = []
        thresholds: list[tuple[str, float]] = []
        for level, spec in enumerate(config.lods, start=1):
            at = _at(sidecar, spec.line)
            k: int | None
            if spec.bones is not None:
                k = spec.bones
                if not 1 <= k <= n:
                    self.add("lod-bones-out-of-range", f"{at}: LOD{level} keeps bones: {k}, but the "
                             f"skeleton has {n} joints", line=spec.line, sidecar=side)
                    k = None  # one cause, one finding: the later LOD checks skip it
            elif spec.percent is not None:
                k = max(1, int(np.floor(spec.percent * n / 100.0 + 0.5)))
            elif order is None or spec.bones_auto:  # a budget's count is measured by build
                k = None  # a threshold needs every joint's importance
            else:
                k = int(np.count_nonzero(order.effective >= spec.threshold))
                if k == 0:
                    self.add("lod-bones-out-of-range", f"{at}: LOD{level} threshold importance: "
                             f"{spec.threshold:g} is above every joint's effective importance (at "
                             f"most {order.effective[0]:g}); the LOD would keep only the first "
                             "joint", line=spec.line, sidecar=side)
                    k = None
            if order is not None and k is not None and spec.threshold is None:
                k = order_mod.pair_boundary(order, k)  # as build cuts: mirror pairs stay whole
            counts.append(k)
            if order is not None and k is not None:
                threshold = spec.threshold if spec.threshold is not None else order.effective[k - 1]
                thresholds.append((f"LOD{level} ({k} bones)", float(threshold)))
        previous, label = n, "LOD0 (every joint)"
        for level, (spec, k) in enumerate(zip(config.lods, counts), start=1):
            if k is None:
                continue
            if k >= previous:
                self.add("lod-not-decreasing", f"{_at(sidecar, spec.line)}: LOD{level} keeps {k} "
                         f"bones, no fewer than {label} ({previous})", line=spec.line, sidecar=side)
            previous, label = k, f"LOD{level}"
        if order is not None:
            for level, (spec, k) in enumerate(zip(config.lods, counts), start=1):
                if k is None or order_mod.threshold_exact(order, k):
                    continue
                tie = order.effective[k - 1]
                selected = int(np.count_nonzero(order.effective >= tie))
                kept = int(sk.nodes[order.new_to_old[k - 1]])
                dropped = int(sk.nodes[order.new_to_old[k]])
                self.add("lod-threshold-tie", f"{_at(sidecar, spec.line)}: LOD{level} ({k} bones) "
                         f"cuts between joints of equal effective importance {tie:g}: "
                         f"{_node(self.gltf, kept)} is kept and {_node(self.gltf, dropped)} is "
                         f"not, so a runtime animating joints while effective importance >= "
                         f"{tie:g} animates {selected} bones, not {k}", line=spec.line,
                         sidecar=side)
        return thresholds

    # (9) Animations.

    def animations(self) -> None:
        gltf = self.gltf
        for a, anim in enumerate(gltf.get("animations", [])):
            drives: dict[int, list[str]] = {}
            rotations: set[int] = set()
            for channel in anim.get("channels", []):
                target = channel["target"]
                what = f"{_node(gltf, target['node'])} {target.get('path')}" if "node" in target \
                    else f"{target.get('path')}"
                drives.setdefault(channel["sampler"], []).append(what)
                if target.get("path") == "rotation" and "node" in target:
                    rotations.add(channel["sampler"])
            name = _anim(gltf, a)
            for s, sampler in enumerate(anim.get("samplers", [])):
                driven = ", ".join(drives.get(s, [])[:LISTED]) or "nothing"
                times = self.decoded(sampler["input"], "anim-times-not-increasing",
                                     f"{name} sampler {s} (drives {driven})",
                                     _ptr("animations", a, "samplers", s, "input"))
                if times is None:
                    continue
                t = np.asarray(times)[:, 0]
                bad = ~np.isfinite(t)
                bad[1:] |= ~(np.diff(t) > 0)
                if bad.any():
                    i = int(np.flatnonzero(bad)[0])
                    step = f"{t[i - 1]:g} then {t[i]:g}" if i else f"{t[i]:g}"
                    self.add("anim-times-not-increasing", f"{name} sampler {s} (drives {driven}): "
                             f"key times do not strictly increase at key {i} ({step}); "
                             f"{int(bad.sum())} bad key(s)",
                             _ptr("animations", a, "samplers", s, "input"))
                if s in rotations:
                    self.rotation_keys(a, s, sampler, f"{name} sampler {s} (drives {driven})")

    def rotation_keys(self, a: int, s: int, sampler: dict, where: str) -> None:
        from skellod_cli.components import NORM_MAX

        acc = self.gltf["accessors"][sampler["output"]]
        q = self.decoded(sampler["output"], "anim-rotation-not-unit", where,
                         _ptr("animations", a, "samplers", s, "output"))
        if q is None:
            return
        q = np.asarray(q)
        if q.shape[1] != 4:
            return
        if sampler.get("interpolation") == "CUBICSPLINE":
            if len(q) % 3:
                return
            q = q.reshape(-1, 3, 4)[:, 1]  # tangents need not be unit, only the values
        length = np.linalg.norm(q, axis=1)
        # A normalized integer key is off by up to one unit per component.
        tol = max(UNIT_TOLERANCE, 2.0 / NORM_MAX.get(acc["componentType"], 1 << 30))
        bad = ~np.isfinite(length) | (np.abs(length - 1.0) > tol)
        if bad.any():
            lo, hi = float(np.nanmin(length[bad])), float(np.nanmax(length[bad]))
            self.add("anim-rotation-not-unit", f"{where}: {int(bad.sum())} of {len(q)} rotation "
                     f"keys are not unit quaternions (lengths {lo:.6g} to {hi:.6g})",
                     _ptr("animations", a, "samplers", s, "output"))


# --- reading ----------------------------------------------------------------------------------


def _read(path: Path, resource_root: Path | None) -> tuple[Document, dict, list[tuple[str, str, str]]]:
    """The document, the glTF JSON the rules check, and (code, message, pointer) of each
    dangling reference patched out of it.

    The reader rejects some problems that are rules here: too few inverse bind matrices, a
    channel target past the node array, a joint listed twice, malformed JOINTS_n/WEIGHTS_n.
    On failure the file is read once more with those patched; any other problem keeps the
    reader's own error.
    """
    try:
        doc = read(path, resource_root, strict=False)
        return doc, doc.json, []
    except InputError as exc:
        first = exc
    except (TypeError, ValueError, KeyError, IndexError, AttributeError, RecursionError) as exc:
        # A JSON shape the structure check does not expect (e.g. a list where a number belongs):
        # the file is malformed either way, and one file must not end the report of the others.
        raise InputError(f"malformed glTF JSON ({type(exc).__name__}: {exc})", path.name,
                         hint="run the Khronos glTF-Validator for the details") from None
    try:
        patched = _read_patched(path, resource_root)
    except (SkellodError, OSError, ValueError, KeyError, TypeError, IndexError, AttributeError):
        patched = None
    if patched is None:
        raise first
    return patched


def _read_patched(path: Path, resource_root: Path | None):
    """The reader's steps, with the rule-checked problems patched between parsing and checking.

    Two copies, with the same accessors: the Document (for decoding) holds `checked`, where
    duplicate joints are replaced by placeholder nodes and malformed influence sets are left
    out; the rules check `gltf`, where only the dangling references are removed, so they still
    see those problems (and never decode a malformed influence set).
    """
    from skellod_cli.gltf_io import reader, resources, structure

    name = path.name
    raw = resources.read_file(path, reader.MAX_INPUT_BYTES, name)  # never blocks on a pipe
    is_glb = raw[:4] == b"glTF"
    json_bytes, bin_chunk = reader._split_glb(raw, name) if is_glb else (raw, None)
    gltf = reader._parse_json(json_bytes, name)
    patches = _patch_references(gltf)
    checked = copy.deepcopy(gltf)
    if not _patch_for_checks(checked) and not patches:
        return None
    reader._refuse_unsupported(checked, name)
    structure.check_top(checked, name)
    root = Path(resource_root) if resource_root else path.parent
    buffers = reader._load_buffers(checked, bin_chunk, path, root, name)
    graph = structure.check(checked, buffers, name, strict=False)
    doc = Document(path=path, json=checked, buffers=buffers, root=root, is_glb=is_glb,
                   problems=graph)
    return doc, gltf, patches


def _patch_for_checks(gltf: dict) -> bool:
    """Make duplicate joints and malformed influence sets pass the structure check; whether
    anything changed. The rules report both from the unpatched JSON."""
    changed = False
    nodes = gltf.get("nodes") if isinstance(gltf.get("nodes"), list) else None
    for skin in gltf.get("skins") if isinstance(gltf.get("skins"), list) else []:
        joints = skin.get("joints") if isinstance(skin, dict) else None
        if nodes is None or not isinstance(joints, list):
            continue
        seen = set()
        for k, j in enumerate(joints):
            if _is_index(j, len(nodes)) and j in seen:
                nodes.append({})  # a fresh node keeps every later index of the skin valid
                joints[k] = len(nodes) - 1
                changed = True
            seen.add(j)
    accessors = gltf.get("accessors") if isinstance(gltf.get("accessors"), list) else []

    def usable(a, kind: str, count) -> bool:
        acc = accessors[a] if _is_index(a, len(accessors)) else None
        if not isinstance(acc, dict) or acc.get("type") != "VEC4":
            return False
        if count is not None and acc.get("count") != count:
            return False
        return (acc.get("componentType"), bool(acc.get("normalized", False))) in _INFLUENCE_FORMATS[kind]

    for mesh in gltf.get("meshes") if isinstance(gltf.get("meshes"), list) else []:
        prims = mesh.get("primitives") if isinstance(mesh, dict) else None
        for prim in prims if isinstance(prims, list) else []:
            attrs = prim.get("attributes") if isinstance(prim, dict) else None
            if not isinstance(attrs, dict):
                continue
            pos = attrs.get("POSITION")
            count = accessors[pos].get("count") if _is_index(pos, len(accessors)) and \
                isinstance(accessors[pos], dict) else None
            i = 0
            while f"JOINTS_{i}" in attrs or f"WEIGHTS_{i}" in attrs:
                keys = (f"JOINTS_{i}", f"WEIGHTS_{i}")
                if not all(k in attrs and usable(attrs[k], k.split("_")[0], count) for k in keys):
                    for k in keys:
                        attrs.pop(k, None)
                    changed = True
                i += 1
    return changed


# (component type, normalized) that glTF allows for the influence attributes.
_INFLUENCE_FORMATS = {"JOINTS": {(5121, False), (5123, False)},
                      "WEIGHTS": {(5126, False), (5121, True), (5123, True)}}


def _patch_references(gltf: dict) -> list[tuple[str, str, str]]:
    """Remove short inverse bind matrix references and channel targets past the node array."""
    out = []
    nodes = gltf.get("nodes") if isinstance(gltf.get("nodes"), list) else []
    accessors = gltf.get("accessors") if isinstance(gltf.get("accessors"), list) else []
    skins = gltf.get("skins") if isinstance(gltf.get("skins"), list) else []
    for s, skin in enumerate(skins):
        if not isinstance(skin, dict) or not isinstance(skin.get("joints"), list):
            continue
        ibm = skin.get("inverseBindMatrices")
        if _is_index(ibm, len(accessors)) and isinstance(accessors[ibm], dict):
            count = accessors[ibm].get("count")
            if isinstance(count, int) and count < len(skin["joints"]):
                out.append(("ibm-count", f"{_skin(gltf, s)} has {count} inverse bind matrices "
                            f"(accessor {ibm}) for {len(skin['joints'])} joints; the checks below "
                            "use identity matrices", _ptr("skins", s, "inverseBindMatrices")))
                del skin["inverseBindMatrices"]
    animations = gltf.get("animations") if isinstance(gltf.get("animations"), list) else []
    for a, anim in enumerate(animations):
        channels = anim.get("channels") if isinstance(anim, dict) else None
        for c, channel in enumerate(channels if isinstance(channels, list) else []):
            target = channel.get("target") if isinstance(channel, dict) else None
            if isinstance(target, dict) and "node" in target and not _is_index(target["node"], len(nodes)):
                out.append(("anim-target-missing", f"{_anim(gltf, a)} channel {c} "
                            f"({target.get('path')}) targets node {target['node']!r}, but the "
                            f"file has {len(nodes)} nodes",
                            _ptr("animations", a, "channels", c, "target", "node")))
                del target["node"]
    return out


def _is_index(value, count: int) -> bool:
    return isinstance(value, int) and not isinstance(value, bool) and 0 <= value < count


# --- small helpers ----------------------------------------------------------------------------


def _ptr(*parts) -> str:
    """RFC 6901 JSON pointer from path parts."""
    return "".join("/" + str(p).replace("~", "~0").replace("/", "~1") for p in parts)


def _name(gltf: dict, kind: str, index: int) -> str | None:
    items = gltf.get(kind, [])
    name = items[index].get("name") if 0 <= index < len(items) else None
    return name if isinstance(name, str) and name else None


def _node(gltf: dict, n: int, extra: str = "") -> str:
    """"'Hips' (node 3)" or "node 3 (unnamed)", with `extra` inside the parentheses."""
    name = _name(gltf, "nodes", n)
    more = f", {extra}" if extra else ""
    return f"'{name}' (node {n}{more})" if name else f"node {n} (unnamed{more})"


def _skin(gltf: dict, s: int) -> str:
    name = _name(gltf, "skins", s)
    return f"skin {s} ('{name}')" if name else f"skin {s}"


def _prim(gltf: dict, m: int, p: int) -> str:
    name = _name(gltf, "meshes", m)
    return f"mesh {m} ('{name}') primitive {p}" if name else f"mesh {m} primitive {p}"


def _anim(gltf: dict, a: int) -> str:
    name = _name(gltf, "animations", a)
    return f"animation {a} ('{name}')" if name else f"animation {a}"


def _list_nodes(gltf: dict, nodes: list[int]) -> str:
    shown = ", ".join(_node(gltf, int(n)) for n in nodes[:LISTED])
    return shown + (f" and {len(nodes) - LISTED} more" if len(nodes) > LISTED else "")


def _chain(n: int, parents: np.ndarray) -> list[int]:
    """`n` and its ancestors up to its scene root; the graph is acyclic by now."""
    out = [n]
    while parents[out[-1]] != -1 and len(out) <= len(parents):
        out.append(int(parents[out[-1]]))
    return out


def _at(sidecar: Path, line: int | None) -> str:
    return f"{sidecar.name} line {line}" if line is not None else sidecar.name


def _did_you_mean(word: str, choices) -> str:
    close = difflib.get_close_matches(word, sorted(choices), n=1)
    return f"; did you mean '{close[0]}'?" if close else ""


def _rule_lines(config: Config, sk) -> list[int | None]:
    """Sidecar line of the rule that gives each joint its importance (None for the default).

    Mirrors sidecar.resolve_importance: exact names and `#<node>` first, then the first pattern.
    """
    exact = {r.key: r.line for r in config.rules if not r.is_pattern}
    patterns = [r for r in config.rules if r.is_pattern]
    out: list[int | None] = []
    for name, node in zip(sk.names, sk.nodes):
        line = exact.get(name, exact.get(f"#{int(node)}"))
        if line is None:
            line = next((r.line for r in patterns if fnmatch.fnmatchcase(name, r.key)), None)
        out.append(line)
    return out


def _yaml_line(path: Path, keys: tuple[str, ...]) -> int | None:
    """Line of the value at `keys` in a YAML file, for problems found after parsing."""
    import yaml

    try:
        node = yaml.compose(path.read_text("utf-8-sig"), Loader=yaml.SafeLoader)
        for key in keys:
            node = next(v for k, v in node.value if getattr(k, "value", None) == key)
        return node.start_mark.line + 1
    except Exception:  # the line is a courtesy; the sidecar itself was already read
        return None


# --- rendering --------------------------------------------------------------------------------

_COLORS = {ERROR: "\x1b[31;1m", WARNING: "\x1b[33m", INFO: "\x1b[36m"}
_BOLD, _GREEN, _RESET = "\x1b[1m", "\x1b[32m", "\x1b[0m"


def render(report: Report, fmt: str = "text", color: bool = False) -> str:
    """The report in one of FORMATS, as the text to print."""
    if fmt == "text":
        return render_text(report, color)
    if fmt == "json":
        return json.dumps(render_json(report), indent=2) + "\n"
    if fmt == "junit":
        return render_junit(report)
    if fmt == "github":
        return render_github(report)
    raise UsageError(f"unknown format '{fmt}'; use {', '.join(FORMATS)}")


def render_text(report: Report, color: bool = False) -> str:
    """Findings grouped by file, one line each, and a summary line; ANSI colors when `color`."""

    def paint(text: str, code: str) -> str:
        return f"{code}{text}{_RESET}" if color else text

    by_file: dict[str, list[Finding]] = {}
    for f in report.findings:
        by_file.setdefault(f.file, []).append(f)
    lines = []
    for result in report.results:
        found = by_file.get(result.file, [])
        if not found:
            lines.append(f"{paint(result.file, _BOLD)}: {paint('ok', _GREEN)}")
            continue
        lines.append(f"{paint(result.file, _BOLD)}: {_counts(found)}")
        for f in found:
            where = f"  [{f.pointer}]" if f.pointer else ""
            lines.append(f"  {paint(f'{f.severity:<7}', _COLORS[f.severity])} {f.code}: "
                         f"{f.message}{where}")
    s = report.summary
    lines.append("")
    lines.append(f"{s['files']} file(s) checked: {s['errors']} error(s), {s['warnings']} "
                 f"warning(s), {s['info']} info" + (f"; {s['unreadable']} unreadable"
                                                   if s["unreadable"] else ""))
    return "\n".join(lines) + "\n"


def _counts(findings: list[Finding]) -> str:
    parts = []
    for sev, word in ((ERROR, "error"), (WARNING, "warning"), (INFO, "info")):
        n = sum(1 for f in findings if f.severity == sev)
        if n:
            parts.append(f"{n} {word}{'s' if n > 1 and sev != INFO else ''}")
    return ", ".join(parts)


def render_json(report: Report) -> dict:
    """{"files": [...], "findings": [{"file", "code", "severity", "message", "pointer"}],
    "summary": {...}}."""
    return {"files": report.files, "findings": [f.as_json() for f in report.findings],
            "summary": report.summary}


def render_junit(report: Report) -> str:
    """JUnit XML: a testsuite per file, a testcase per rule that ran on it.

    Error findings are <failure>s, an unreadable file is an <error> (the tests could not run),
    warnings and info go to the testcase's <system-out>, ignored rules are <skipped>.
    """
    import xml.etree.ElementTree as ET

    by_key: dict[tuple[str, str], list[Finding]] = {}
    for f in report.findings:
        by_key.setdefault((f.file, f.code), []).append(f)
    root = ET.Element("testsuites", name="skellod validate")
    totals = {"tests": 0, "failures": 0, "errors": 0, "skipped": 0}
    for result in report.results:
        suite = ET.SubElement(root, "testsuite", name=result.file)
        counts = {"tests": 0, "failures": 0, "errors": 0, "skipped": 0}
        for code in result.rules:
            case = ET.SubElement(suite, "testcase", name=code, classname=result.file)
            counts["tests"] += 1
            if code in report.ignored:
                ET.SubElement(case, "skipped", message="ignored with --ignore")
                counts["skipped"] += 1
                continue
            found = by_key.get((result.file, code), [])
            errors = [f for f in found if f.severity == ERROR]
            if errors:
                kind = "error" if code == "unreadable" else "failure"
                node = ET.SubElement(case, kind, message=errors[0].message, type=code)
                node.text = "\n".join(f.message for f in errors)
                counts["errors" if kind == "error" else "failures"] += 1
            others = [f for f in found if f.severity != ERROR]
            if others:
                ET.SubElement(case, "system-out").text = "\n".join(
                    f"{f.severity}: {f.message}" for f in others)
        for key, value in counts.items():
            suite.set(key, str(value))
            totals[key] += value
    for key, value in totals.items():
        root.set(key, str(value))
    ET.indent(root)
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="unicode") + "\n"


def render_github(report: Report) -> str:
    """GitHub workflow commands: `::error file=...,line=...,title=CODE::message` per finding."""
    kinds = {ERROR: "error", WARNING: "warning", INFO: "notice"}
    lines = []
    for f in report.findings:
        props = [f"file={_gh_prop(f.sidecar or f.file if f.line is not None else f.file)}"]
        if f.line is not None:
            props.append(f"line={f.line}")
        props.append(f"title={_gh_prop(f.code)}")
        lines.append(f"::{kinds[f.severity]} {','.join(props)}::{_gh_data(f.message)}")
    s = report.summary
    lines.append(f"skellod validate: {s['files']} file(s), {s['errors']} error(s), "
                 f"{s['warnings']} warning(s)")
    return "\n".join(lines) + "\n"


def _gh_data(text: str) -> str:
    return text.replace("%", "%25").replace("\r", "%0D").replace("\n", "%0A")


def _gh_prop(text: str) -> str:
    return _gh_data(text).replace(":", "%3A").replace(",", "%2C")

