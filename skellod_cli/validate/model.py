"""Options, findings and the report of a `validate` run."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from skellod_cli.validate.codes import ERROR, INFO, SEVERITIES, WARNING  # noqa: F401


@dataclass(frozen=True)
class ValidateOptions:
    importance: Path | None = None     # sidecar for every file; default `<stem>.skellod.yaml` beside each
    max_bones: int | None = None       # joints per skin; beats the sidecar's validate: and the profile
    max_influences: int | None = None  # distinct weighted joints per vertex
    max_depth: int | None = None       # joints on the path from a root, the root counting 1
    profile: str | None = None         # a name in PROFILES; beats the sidecar's validate.profile
    strict: bool = False               # warnings but STYLE_RULES become errors (severity, exit code)
    ignore: tuple[str, ...] = ()       # codes left out of the report entirely
    resource_root: Path | None = None  # folder URIs may resolve into; default each file's folder


VALIDATE_DEFAULTS = ValidateOptions()


@dataclass(frozen=True)
class Finding:
    """One problem. `file` is the asset as given; `pointer` a JSON pointer into its glTF JSON;
    `line` a line of the sidecar, which is then named in `sidecar`; `khronos` the Khronos
    glTF-Validator's code for the problem and `count` how many issues it reports for it."""

    file: str
    code: str
    severity: str
    message: str
    pointer: str | None = None
    line: int | None = None
    sidecar: str | None = None
    khronos: str | None = None
    count: int = 1

    def as_json(self) -> dict:
        return {"file": self.file, "code": self.code, "severity": self.severity,
                "message": self.message, "pointer": self.pointer, "khronos": self.khronos,
                "count": self.count}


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
