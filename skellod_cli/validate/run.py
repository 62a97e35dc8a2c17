"""Running `validate`: every file checked independently, each as a flat list of stages."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from skellod_cli.config import Config, ValidateTargets, load
from skellod_cli.errors import (
    ConfigError,
    InputError,
    SkellodError,
    UnreadableConfig,
    Unsupported,
    UsageError,
    did_you_mean,
)
from skellod_cli.gltf_io.accessors import decode_accessor, to_float
from skellod_cli.gltf_io.reader import SUFFIXES
from skellod_cli.rules import Problem
from skellod_cli.rules import data as data_rules
from skellod_cli.rules import nodes as node_rules
from skellod_cli.rules import sidecar as sidecar_rules
from skellod_cli.rules import views as view_rules
from skellod_cli.sidecar import load_config
from skellod_cli.validate import animations, graph, influences, reading, sidecar
from skellod_cli.validate.codes import (
    ANIMATION_RULES,
    DATA_RULES,
    ERROR,
    HIERARCHY_RULES,
    LAYOUT_RULES,
    NODE_RULES,
    PROFILES,
    RULES,
    SKELETON_RULES,
    STYLE_RULES,
    WARNING,
    khronos,
    severity,
)
from skellod_cli.validate.model import (
    VALIDATE_DEFAULTS,
    FileResult,
    Finding,
    Report,
    ValidateOptions,
)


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
                findings.append(finding(str(given), "no-files", f"folder {given} holds no .gltf, "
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
            fc = FileCheck(path, options)
            check_file(fc)
            findings.extend(fc.findings)
            # Every code with a finding is a rule that ran, so JUnit shows each finding.
            fc.mark(*(f.code for f in fc.findings))
            results.append(FileResult(fc.label, fc.readable, tuple(fc.ran)))
    findings = [f for f in findings if f.code not in options.ignore]
    if options.strict:
        findings = [dataclasses.replace(f, severity=ERROR)
                    if f.severity == WARNING and f.code not in STYLE_RULES else f for f in findings]
    return Report(findings=findings, results=results, ignored=tuple(options.ignore))


def _check_options(options: ValidateOptions) -> None:
    if options.profile is not None and options.profile not in PROFILES:
        raise UsageError(f"unknown profile '{options.profile}'; choose one of "
                         f"{', '.join(PROFILES)}{did_you_mean(options.profile, PROFILES)}")
    for name in ("max_bones", "max_influences", "max_depth"):
        value = getattr(options, name)
        if value is not None and (not isinstance(value, int) or value < 1):
            raise UsageError(f"--{name.replace('_', '-')} must be a positive integer, not {value!r}")
    for code in options.ignore:
        if code not in RULES:
            raise UsageError(f"unknown code '{code}' in --ignore{did_you_mean(code, RULES)}",
                             hint="the README lists every code")
        if code == "unreadable":
            raise UsageError("'unreadable' cannot be ignored: nothing else can be checked in such "
                             "a file")
    if options.importance is not None and not Path(options.importance).is_file():
        raise UsageError(f"sidecar {options.importance} not found")


def finding(file: str, code: str, message: str, pointer: str | None = None,
            line: int | None = None, sidecar: str | None = None, count: int = 1,
            relaxed: tuple[str, ...] = ()) -> Finding:
    level = WARNING if code in relaxed and severity(code) == ERROR else severity(code)
    return Finding(file=file, code=code, severity=level, message=message, pointer=pointer,
                   line=line, sidecar=sidecar, khronos=khronos(code), count=count)


class FileCheck:
    """The state of one file's checks: what was read, the findings, the rules that ran."""

    def __init__(self, path: Path, options: ValidateOptions):
        self.path = path
        self.label = str(path)
        self.options = options
        self.findings: list[Finding] = []
        self.ran: list[str] = ["unreadable"]
        self.readable = True
        self.doc = None
        self.gltf: dict = {}
        self.relaxed: tuple[str, ...] = ()  # codes the profile makes warnings
        self.compressed: set[int] = set()  # accessors whose values could not be checked
        self.missing_joints: dict[int, int] = {}  # skin -> how many of its joints are no node

    def add(self, code: str, message: str, pointer: str | None = None, line: int | None = None,
            sidecar: str | None = None, count: int = 1) -> None:
        self.findings.append(finding(self.label, code, message, pointer, line, sidecar, count,
                                     self.relaxed))

    def report(self, problems: list[Problem]) -> None:
        """Problems the shared rules found in the glTF, as findings."""
        for p in problems:
            self.add(p.code, p.message, p.pointer, count=p.count)

    def mark(self, *codes: str) -> None:
        self.ran.extend(c for c in codes if c not in self.ran)

    def decoded(self, index: int, code: str, where: str, pointer: str) -> np.ndarray | None:
        """Accessor `index` as floats, or None after reporting under `code` the values the
        reader refuses to decode (NaN or infinity where they must be finite). Values in a
        buffer declared without data are not checked, as by the glTF-Validator."""
        values, refused = self._floats(index)
        if refused is not None:
            self.add(code, f"{where}: {refused.message}", pointer)
        return values

    def raw_floats(self, index: int) -> np.ndarray | None:
        """Accessor `index` as floats, non-finite values included (the reader refuses them
        where they must be finite; a rule counts them); None when there is no data to read."""
        values, refused = self._floats(index)
        if refused is None:
            return values
        acc = self.gltf["accessors"][index]
        raw = decode_accessor(self.doc.json, self.doc.buffers, index, self.doc.name)
        return to_float(raw, acc["componentType"], acc.get("normalized", False))

    def _floats(self, index: int) -> tuple[np.ndarray | None, InputError | None]:
        """Accessor `index` as the reader gives it, or None with the reader's refusal (None
        too, and no refusal, when there is no data to read)."""
        if not self.doc.has_data(index):
            self.compressed.add(index)
            return None, None
        try:
            return self.doc.floats(index), None
        except Unsupported:
            self.compressed.add(index)
            return None, None
        except InputError as exc:
            return None, exc


def check_file(fc: FileCheck) -> None:
    try:
        fc.doc, fc.gltf, patched, failed = reading.read(fc.path, fc.options.resource_root)
    except SkellodError as exc:
        _unreadable(fc, exc)
        gltf = reading.json_only(fc.path)
        if gltf is not None:  # where the bytes sit is known without reading them
            fc.mark(*LAYOUT_RULES)
            fc.report(view_rules.problems(gltf))
        return
    for exc in failed:  # still unreadable, but the rules that need no data run
        _unreadable(fc, exc)
    try:
        _stages(fc, patched)
    except SkellodError as exc:  # data that only decoding reveals, e.g. a bad sparse accessor
        _unreadable(fc, exc)


def _unreadable(fc: FileCheck, exc: SkellodError) -> None:
    hint = f" (hint: {exc.hint})" if exc.hint else ""
    fc.add("unreadable", f"{exc.message}{hint}")
    fc.readable = False


def _stages(fc: FileCheck, patched: list[Problem]) -> None:
    from skellod_cli import skeleton as skeleton_mod

    config, side = _sidecar(fc)
    targets = _targets(fc, config, side)
    fc.report(patched)
    for p in patched:
        if p.code in ("skin-reference-missing", "skin-reference-invalid") and "/joints/" in p.pointer:
            skin = int(p.pointer.split("/")[2])
            fc.missing_joints[skin] = fc.missing_joints.get(skin, 0) + 1
    fc.mark(*HIERARCHY_RULES)
    fixed = graph.hierarchy(fc)
    fc.mark(*NODE_RULES)
    fc.report(node_rules.problems(fc.gltf))
    fc.mark(*LAYOUT_RULES)
    layout = view_rules.problems(fc.gltf)
    fc.report(layout)
    fc.doc.leave_unchecked(view_rules.misplaced(fc.gltf, layout))
    fc.mark("skin-attributes-unpaired", "skin-attributes-gap", "skin-attributes-format",
            "skin-attributes-count")
    unpaired = influences.attributes(fc)
    if fc.gltf.get("skins"):
        fc.mark(*SKELETON_RULES)
        fixed = graph.skins(fc, fixed)
        sk = skeleton_mod.from_gltf(fixed, fc.doc.name)
        graph.names(fc, sk)
        stats = influences.vertices(fc, sk, unpaired)
        if stats["complete"]:  # unread weights would make their joints look unweighted
            influences.unweighted(fc, sk, stats["totals"])
        influences.target_checks(fc, sk, stats, targets)
        if config is not None and config.path is not None:
            sidecar.importance(fc, config, side, sk)
    else:
        fc.mark("no-skins")
        fc.add("no-skins", "has no skins; the skeleton rules do not apply")
    fc.mark(*DATA_RULES)
    fc.report(data_rules.mesh_problems(fc.doc))
    fc.report(data_rules.bounds_problems(fc.doc))
    fc.mark(*ANIMATION_RULES)
    animations.animations(fc)
    fc.compressed |= {i for i in range(len(fc.gltf.get("accessors", []))) if not fc.doc.has_data(i)}
    if fc.compressed:
        fc.mark("data-compressed")
        fc.add("data-compressed", f"{len(fc.compressed)} accessor(s) hold data skellod cannot "
               "decode (Draco or meshopt compressed, misplaced in their buffer view, or in a "
               "buffer without data or that cannot be read): the rules that need their values "
               "did not run on them",
               count=len(fc.compressed))


def _sidecar(fc: FileCheck) -> tuple[Config | None, Path | None]:
    """The sidecar's Config, found as build finds it (DEFAULT when there is none); its problems
    of content are reported."""
    try:
        config = load_config(fc.path, fc.options.importance, strict=False)
    except UnreadableConfig:
        raise  # exit 2
    except ConfigError as exc:  # a folder profile is checked on its own, and whole
        profile = Path(exc.file)
        fc.mark("sidecar-invalid")
        sidecar.report(fc, sidecar_rules.content_problems(load(profile, strict=False)), profile)
        return None, profile
    if config.path is None:
        return config, None
    fc.mark("sidecar-invalid")
    sidecar.report(fc, sidecar_rules.content_problems(config), config.path)
    return config, config.path


def _targets(fc: FileCheck, config: Config | None, side: Path | None) -> dict[str, tuple[int, str]]:
    """Each target as (value, where it came from): options beat the sidecar beat the profile."""
    targets = config.validate if config is not None else ValidateTargets()
    name, source = fc.options.profile, "--profile"
    if name is None and targets.profile is not None and targets.profile in PROFILES:
        name, source = targets.profile, f"{side.name} validate.profile"
    if name is not None:
        fc.relaxed = PROFILES[name].relaxed
    out: dict[str, tuple[int, str]] = {}
    for key in ("max_bones", "max_influences", "max_depth"):
        if getattr(fc.options, key) is not None:
            out[key] = (getattr(fc.options, key), f"--{key.replace('_', '-')}")
        elif getattr(targets, key) is not None:
            out[key] = (getattr(targets, key), f"{side.name} validate.{key}")
        elif name is not None:
            out[key] = (getattr(PROFILES[name], key), f"profile '{name}' via {source}")
    return out
