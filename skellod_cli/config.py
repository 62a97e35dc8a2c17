"""The sidecar YAML (`<stem>.skellod.yaml`) as frozen dataclasses, checked strictly.

The YAML is composed into nodes with PyYAML's safe loader and read node by node, so every
problem carries its line, nothing is ever constructed from a tag, and a key that YAML would turn
into a boolean, a number, a date or null (`No`, `on`, `1e3`, `2024-01-01`, `~`) is reported with
the fix instead of silently matching nothing. All problems are collected before failing.
"""

from __future__ import annotations

import dataclasses
import math
import os
import re
import stat
from dataclasses import dataclass, field
from pathlib import Path

import yaml

from skellod_cli.errors import ConfigError, UnreadableConfig, did_you_mean
from skellod_cli.rules.profiles import PROFILES

FORMAT_VERSION = 1
MAX_BYTES = 1024 * 1024
MAX_NODES = 100_000  # bounds the work of alias expansion ("billion laughs")
MAX_DEPTH = 20  # a sidecar nests three levels; thousands would overflow the YAML composer
MAX_NUMBER = 1e300  # larger numbers overflow on the way to float64 arithmetic
MAX_INFLUENCES = 8
MAX_LODS = 64  # each LOD is a file; real chains have a handful
SUFFIX = ".skellod.yaml"
PROFILE = "skellod.yaml"  # a folder profile: applies to every character in its folder and below

_STR = "tag:yaml.org,2002:str"
_TAG_KIND = {
    "tag:yaml.org,2002:bool": "a boolean",
    "tag:yaml.org,2002:int": "a number",
    "tag:yaml.org,2002:float": "a number",
    "tag:yaml.org,2002:null": "null",
    "tag:yaml.org,2002:timestamp": "a date",
}
_STANDARD_TAGS = set(_TAG_KIND) | {_STR, "tag:yaml.org,2002:map", "tag:yaml.org,2002:seq"}
_PERCENT = re.compile(r"^\s*(\d+(?:\.\d+)?)\s*%\s*$")


@dataclass(frozen=True)
class ImportanceRule:
    """One entry of `importance:`: an exact name, a `#<node>` token, or a glob pattern."""

    key: str
    value: float
    line: int
    inherited: bool = False  # from a folder profile: matching no joint of this character is fine

    @property
    def is_pattern(self) -> bool:
        return any(c in self.key for c in "*?[")


@dataclass(frozen=True)
class LodSpec:
    """One entry of `lods:`; exactly one of `bones` (count), `percent` or `threshold` is set."""

    line: int
    bones: int | None = None
    percent: float | None = None
    threshold: float | None = None
    triangles: float = 1.0
    max_influences: int = 4
    max_error: float | None = None
    screen_coverage: float | None = None


@dataclass(frozen=True)
class ValidateTargets:
    max_bones: int | None = None
    max_influences: int | None = None
    max_depth: int | None = None
    profile: str | None = None


@dataclass(frozen=True)
class Config:
    """A checked sidecar. `path` is None for the built-in default (no sidecar found)."""

    path: Path | None
    default_importance: float | None = 1.0
    rules: tuple[ImportanceRule, ...] = ()
    lods: tuple[LodSpec, ...] = ()
    validate: ValidateTargets = field(default_factory=ValidateTargets)
    problems: tuple[tuple[int | None, str], ...] = ()  # kept, not raised, by parse(strict=False)
    keys: frozenset[str] = frozenset()  # the top-level keys the file gives
    profile: Path | None = None         # the folder profile combined into it, if any

    @property
    def file(self) -> str | None:
        return self.path.name if self.path else None

    @property
    def sources(self) -> tuple[Path, ...]:
        """Every file this configuration was read from: the sidecar, then the profile."""
        return tuple(dict.fromkeys(p for p in (self.path, self.profile) if p is not None))


DEFAULT = Config(path=None)

LOD_KEYS = {"bones", "importance", "triangles", "max_influences", "max_error", "screen_coverage"}
TOP_KEYS = {"skellod", "default_importance", "importance", "lods", "validate"}
VALIDATE_KEYS = {"max_bones", "max_influences", "max_depth", "profile"}


def sidecar_for(asset: Path) -> Path:
    """Where the sidecar of `asset` is looked for: `<stem>.skellod.yaml` beside it."""
    return asset.with_name(asset.stem + SUFFIX)


def find_profile(asset: Path, root: Path | None = None) -> Path | None:
    """The nearest `skellod.yaml` in the folder of `asset` or a parent folder, looking no higher
    than `root` (a batch's folder) or, without one, up to the filesystem root."""
    folder = Path(os.path.abspath(asset)).parent
    top = Path(os.path.abspath(root)) if root is not None else None
    while True:
        candidate = folder / PROFILE
        if candidate.is_file():
            return candidate
        if folder == top or folder.parent == folder:
            return None
        folder = folder.parent


def for_asset(asset: Path, importance: Path | None = None, strict: bool = True,
              root: Path | None = None) -> Config:
    """The configuration of `asset`, the same for every command.

    `importance` given: that file alone. Otherwise `<stem>.skellod.yaml` beside the asset
    combined with the nearest folder profile (see `combine`), either one alone, or DEFAULT.
    A profile is always checked strictly: its problems raise ConfigError naming its path.
    """
    if importance is not None:
        return load(Path(importance), strict)
    own_path = sidecar_for(Path(asset))
    own = load(own_path, strict) if own_path.exists() else None
    profile_path = find_profile(asset, root)
    if profile_path is None:
        return own or DEFAULT
    try:
        profile = load(profile_path)
    except ConfigError as exc:
        exc.file = str(profile_path)
        raise
    return combine(own, profile)


def combine(own: Config | None, profile: Config) -> Config:
    """A character's sidecar over its folder profile: the character's file wins key by key.

    `default_importance` and `lods` come from the sidecar when it gives them, else from the
    profile; `validate:` targets likewise one by one. `importance` rules are merged: the
    sidecar's, then the profile's for keys the sidecar does not give. Profile rules that match
    no joint of a character are not a problem: one profile serves a whole rig family.
    """
    own_keys = {r.key for r in own.rules} if own is not None else set()
    inherited = tuple(dataclasses.replace(r, inherited=True) for r in profile.rules
                      if r.key not in own_keys)
    if own is None:
        return dataclasses.replace(profile, rules=inherited, profile=profile.path)
    targets = ValidateTargets(**{f.name: _first(getattr(own.validate, f.name),
                                               getattr(profile.validate, f.name))
                                 for f in dataclasses.fields(ValidateTargets)})
    return dataclasses.replace(
        own,
        default_importance=_first(own.default_importance, profile.default_importance),
        rules=own.rules + inherited,
        lods=own.lods if "lods" in own.keys else profile.lods,
        validate=targets,
        profile=profile.path,
    )


def _first(value, fallback):
    return value if value is not None else fallback


def load(path: Path, strict: bool = True) -> Config:
    """Read and check a sidecar file. Raises ConfigError listing every problem with its line,
    or UnreadableConfig when the file is refused as a whole (see errors.UnreadableConfig).

    With `strict` False, problems of content (not of YAML syntax) are kept in `problems`, so
    they can be reported together with those found against the skeleton.
    """
    path = Path(path)
    data = _read_sidecar(path)
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError:
        raise UnreadableConfig([(None, "sidecar is not UTF-8 text")], path.name) from None
    return parse(text, path, strict)


def _read_sidecar(path: Path) -> bytes:
    """The file's bytes; a pipe, a device or a file over MAX_BYTES is refused before reading."""
    name = path.name
    try:
        # Non-blocking, so a named pipe fails at fstat instead of waiting for a writer.
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_CLOEXEC", 0))
    except FileNotFoundError:
        raise UnreadableConfig([(None, "sidecar file not found")], str(path)) from None
    except OSError as exc:
        raise UnreadableConfig([(None, f"cannot read sidecar: {exc.strerror}")], name) from None
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            raise UnreadableConfig([(None, "sidecar is not a regular file")], name)
        if st.st_size > MAX_BYTES:
            raise UnreadableConfig([(None, f"sidecar is {st.st_size} bytes; the limit is "
                                          f"{MAX_BYTES}")], name)
        data = os.read(fd, MAX_BYTES + 1)
        if len(data) > MAX_BYTES:
            raise UnreadableConfig([(None, "sidecar is larger than the limit of "
                                          f"{MAX_BYTES} bytes")], name)
        return data
    except OSError as exc:
        raise UnreadableConfig([(None, f"cannot read sidecar: {exc.strerror}")], name) from None
    finally:
        os.close(fd)


def parse(text: str, path: Path | None = None, strict: bool = True) -> Config:
    """Check sidecar YAML text; `path` names it in messages."""
    name = path.name if path else "<sidecar>"
    if len(text) > MAX_BYTES:
        raise UnreadableConfig([(None, f"sidecar is larger than the limit of {MAX_BYTES} bytes")],
                               name)
    try:
        _prescan(text, name)
        root = yaml.compose(text, Loader=yaml.SafeLoader)
    except yaml.MarkedYAMLError as exc:
        line = exc.problem_mark.line + 1 if exc.problem_mark else None
        raise UnreadableConfig([(line, f"invalid YAML: {exc.problem}")], name) from None
    except yaml.YAMLError as exc:
        raise UnreadableConfig([(None, f"invalid YAML: {exc}")], name) from None
    except RecursionError:
        raise UnreadableConfig([(None, "YAML is nested too deeply")], name) from None
    reader = _Reader(name)
    config = reader.config(root, path)
    if reader.problems and strict:
        raise ConfigError(reader.problems, name)
    return dataclasses.replace(config, problems=tuple(reader.problems))


def _prescan(text: str, file: str) -> None:
    """Refuse, before composing, YAML nested deeper than MAX_DEPTH and any explicit tag that
    is not a plain string, number, boolean, null, date, mapping or sequence.

    PyYAML's parser is a state machine but its composer recurses once per level, so depth is
    measured on the event stream. Tags are caught here too, wherever they hide (also under a
    key that is unknown and so never read): a tag naming Python code marks a hostile file.
    """
    depth = 0
    for event in yaml.parse(text, Loader=yaml.SafeLoader):
        tag = getattr(event, "tag", None)
        if tag is not None and tag not in _STANDARD_TAGS:
            raise UnreadableConfig([(_mark_line(event), f"YAML tag '{tag[:80]}' is not allowed; "
                                     "a sidecar holds only names and numbers")], file)
        if isinstance(event, (yaml.MappingStartEvent, yaml.SequenceStartEvent)):
            depth += 1
            if depth > MAX_DEPTH:
                raise UnreadableConfig([(_mark_line(event), "YAML is nested more than "
                                         f"{MAX_DEPTH} levels deep")], file)
        elif isinstance(event, (yaml.MappingEndEvent, yaml.SequenceEndEvent)):
            depth -= 1


def _mark_line(event) -> int | None:
    return event.start_mark.line + 1 if event.start_mark else None


class _Reader:
    def __init__(self, file: str):
        self.file = file
        self.problems: list[tuple[int | None, str]] = []
        self.visited = 0

    def add(self, node, text: str) -> None:
        self.problems.append((_line(node), text))

    def visit(self, node) -> bool:
        self.visited += 1
        if self.visited > MAX_NODES:
            raise UnreadableConfig([(_line(node), f"YAML expands to more than {MAX_NODES} nodes "
                                "(alias expansion)")], self.file)
        if node.tag not in _STANDARD_TAGS:
            self.add(node, f"YAML tag '{node.tag}' is not allowed")
            return False
        return True

    def mapping(self, node, what: str) -> list[tuple[str, object, object]]:
        """(key, key node, value node) of a mapping whose keys must be plain strings."""
        if not self.visit(node):
            return []
        if not isinstance(node, yaml.MappingNode):
            self.add(node, f"{what} must be a mapping")
            return []
        out, seen = [], {}
        for k, v in node.value:
            if not self.visit(k):
                continue
            if not isinstance(k, yaml.ScalarNode):
                self.add(k, f"{what}: keys must be plain names")
                continue
            if k.tag != _STR:
                kind = _TAG_KIND.get(k.tag, "not a string")
                self.add(k, f"key '{k.value}' is read by YAML as {kind}; quote it: \"{k.value}\"")
                continue
            if k.value in seen:
                self.add(k, f"{what}: '{k.value}' is given twice (first on line {seen[k.value]})")
                continue
            seen[k.value] = _line(k)
            out.append((k.value, k, v))
        return out

    def number(self, node, what: str, positive: bool = True, integer: bool = False):
        if not self.visit(node):
            return None
        if not isinstance(node, yaml.ScalarNode) or node.tag not in (
                "tag:yaml.org,2002:int", "tag:yaml.org,2002:float"):
            shown = node.value if isinstance(node, yaml.ScalarNode) else "a collection"
            self.add(node, f"{what} must be {'an integer' if integer else 'a number'}, not '{shown}'")
            return None
        try:
            value = yaml.SafeLoader.construct_yaml_int(_dummy, node) if node.tag.endswith("int") \
                else yaml.SafeLoader.construct_yaml_float(_dummy, node)
        except (ValueError, yaml.YAMLError):
            self.add(node, f"{what}: '{node.value}' is not a number")
            return None
        if isinstance(value, float) and not math.isfinite(value):
            self.add(node, f"{what} must be a finite number")
            return None
        if abs(value) > MAX_NUMBER:
            self.add(node, f"{what}: {node.value[:30]} is out of range")
            return None
        if integer and not isinstance(value, int):
            if float(value).is_integer():
                value = int(value)
            else:
                self.add(node, f"{what} must be an integer, not {node.value}")
                return None
        if positive and value <= 0:
            self.add(node, f"{what} must be greater than 0, not {node.value}")
            return None
        return value

    def config(self, root, path: Path | None) -> Config:
        if root is None:
            self.add(None, "sidecar is empty; it needs at least `skellod: 1`")
            return Config(path=path)
        entries = self.mapping(root, "the sidecar")
        keys = {k for k, _, _ in entries}
        if entries and "skellod" not in keys:
            self.add(root, "missing `skellod: 1` (the format version)")
        default = None
        rules: tuple[ImportanceRule, ...] = ()
        lods: tuple[LodSpec, ...] = ()
        targets = ValidateTargets()
        for key, knode, vnode in entries:
            if key == "skellod":
                version = self.number(vnode, "skellod (the format version)", integer=True)
                if version is not None and version != FORMAT_VERSION:
                    self.add(vnode, f"format version {version} is not supported; use 1")
            elif key == "default_importance":
                default = self.number(vnode, "default_importance")
            elif key == "importance":
                rules = self.importance(vnode)
            elif key == "lods":
                lods = self.lods(vnode)
            elif key == "validate":
                targets = self.validate(vnode)
            else:
                self.add(knode, f"unknown key '{key}'{did_you_mean(key, TOP_KEYS)}")
        return Config(path=path, default_importance=default, rules=rules, lods=lods,
                      validate=targets, keys=frozenset(keys))

    def importance(self, node) -> tuple[ImportanceRule, ...]:
        if isinstance(node, yaml.ScalarNode) and node.tag == "tag:yaml.org,2002:null":
            return ()
        rules = []
        for key, knode, vnode in self.mapping(node, "importance"):
            value = self.number(vnode, f"importance of '{key}'")
            if value is not None:
                rules.append(ImportanceRule(key=key, value=float(value), line=_line(knode)))
        return tuple(rules)

    def lods(self, node) -> tuple[LodSpec, ...]:
        if not self.visit(node):
            return ()
        if not isinstance(node, yaml.SequenceNode):
            self.add(node, "lods must be a list, one entry per LOD (`- bones: 30`)")
            return ()
        if len(node.value) > MAX_LODS:
            self.add(node, f"{len(node.value)} LODs; at most {MAX_LODS} are written")
            return ()
        out = []
        for item in node.value:
            fields: dict = {"line": _line(item)}
            entries = self.mapping(item, "a LOD")
            keys = {k for k, _, _ in entries}
            if entries and not keys & {"bones", "importance"}:
                self.add(item, "a LOD needs `bones:` (a count or a percentage) or `importance:` "
                               "(a threshold)")
            if {"bones", "importance"} <= keys:
                self.add(item, "a LOD takes `bones:` or `importance:`, not both")
            for key, knode, vnode in entries:
                if key == "bones":
                    fields.update(self.bones(vnode))
                elif key == "importance":
                    fields["threshold"] = self.number(vnode, "LOD importance threshold")
                elif key == "triangles":
                    value = self.number(vnode, "triangles")
                    if value is not None and value > 1:
                        self.add(vnode, f"triangles is a fraction of LOD0's triangles in (0, 1], "
                                        f"not {vnode.value}")
                    elif value is not None:
                        fields["triangles"] = float(value)
                elif key == "max_influences":
                    value = self.number(vnode, "max_influences", integer=True)
                    if value is not None and not 1 <= value <= MAX_INFLUENCES:
                        self.add(vnode, f"max_influences must be 1 to {MAX_INFLUENCES}, not {value}")
                    elif value is not None:
                        fields["max_influences"] = value
                elif key == "max_error":
                    value = self.number(vnode, "max_error")
                    if value is not None:
                        fields["max_error"] = float(value)
                elif key == "screen_coverage":
                    value = self.number(vnode, "screen_coverage")
                    if value is not None and value > 1:
                        self.add(vnode, f"screen_coverage must be in (0, 1], not {vnode.value}")
                    elif value is not None:
                        fields["screen_coverage"] = float(value)
                else:
                    self.add(knode, f"unknown LOD key '{key}'{did_you_mean(key, LOD_KEYS)}")
            out.append(LodSpec(**{k: v for k, v in fields.items() if v is not None}))
        return tuple(out)

    def bones(self, node) -> dict:
        if isinstance(node, yaml.ScalarNode) and node.tag == _STR:
            match = _PERCENT.match(node.value)
            if not match or not 0 < float(match.group(1)) <= 100:
                self.add(node, f"bones must be a count or a percentage like \"50%\", not "
                               f"'{node.value}'")
                return {}
            return {"percent": float(match.group(1))}
        value = self.number(node, "bones", integer=True)
        return {"bones": value} if value is not None else {}

    def validate(self, node) -> ValidateTargets:
        fields = {}
        for key, knode, vnode in self.mapping(node, "validate"):
            if key == "profile":
                if self.visit(vnode) and isinstance(vnode, yaml.ScalarNode) and vnode.tag == _STR:
                    fields["profile"] = vnode.value
                    if vnode.value not in PROFILES:
                        self.add(vnode, f"unknown profile '{vnode.value}'; choose one of "
                                        f"{', '.join(PROFILES)}{did_you_mean(vnode.value, PROFILES)}")
                else:
                    self.add(vnode, "profile must be a name")
            elif key in VALIDATE_KEYS:
                value = self.number(vnode, key, integer=True)
                if value is not None:
                    fields[key] = value
            else:
                self.add(knode, f"unknown validate key '{key}'{did_you_mean(key, VALIDATE_KEYS)}")
        return ValidateTargets(**fields)


class _Dummy:
    """Stands in for a loader: PyYAML's scalar constructors read `node.value` and the
    constants of infinity and NaN."""

    inf_value = yaml.SafeLoader.inf_value
    nan_value = yaml.SafeLoader.nan_value

    def construct_scalar(self, node):
        return node.value


_dummy = _Dummy()


def _line(node) -> int | None:
    return node.start_mark.line + 1 if node is not None and node.start_mark else None
