"""`verify` and `validate` as API calls returning result objects.

Both run exactly what the command line runs (`verify.run`, `validate.run`) and wrap the report,
so a script reads attributes where the command line prints text or JSON.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from skellod_cli import validate as validate_mod
from skellod_cli import verify as verify_mod
from skellod_cli.progress import SILENT, Progress


@dataclass
class VerifyResult:
    """The deviation of every LOD from the input, played over the clips.

    `report` is the dict `skellod verify --json` prints; `passed` is False when a LOD is over
    its bound (the command line's exit 1).
    """

    report: dict

    @property
    def passed(self) -> bool:
        return bool(self.report["passed"])

    @property
    def lods(self) -> list[dict]:
        return self.report["lods"]

    @property
    def diagonal(self) -> float:
        """Diagonal of the input's bind-pose bounding box, the unit of every `*_rel` error."""
        return float(self.report["diagonal"])

    @property
    def exit_code(self) -> int:
        return 0 if self.passed else 1

    def to_json(self) -> dict:
        return self.report


def verify(input_path: str | Path, manifest_path: str | Path,
           options: verify_mod.VerifyOptions = verify_mod.VERIFY_DEFAULTS,
           progress: Progress = SILENT) -> VerifyResult:
    """Play every clip on the input and on each LOD of the manifest; see `VerifyResult`."""
    return VerifyResult(verify_mod.run(Path(input_path), Path(manifest_path), options, progress))


@dataclass
class ValidateResult:
    """Every finding of every file checked; `exit_code` is the command line's (0, 1 or 2)."""

    report: validate_mod.Report

    @property
    def findings(self) -> list[validate_mod.Finding]:
        return self.report.findings

    @property
    def files(self) -> list[str]:
        return self.report.files

    @property
    def summary(self) -> dict:
        return self.report.summary

    @property
    def exit_code(self) -> int:
        return self.report.exit_code

    @property
    def passed(self) -> bool:
        return self.exit_code == 0

    def to_json(self) -> dict:
        return validate_mod.render_json(self.report)


def validate(paths: str | Path | Sequence[str | Path],
             options: validate_mod.ValidateOptions = validate_mod.VALIDATE_DEFAULTS
             ) -> ValidateResult:
    """Check files and folders (searched recursively); see `ValidateResult`."""
    if isinstance(paths, (str, Path)):
        paths = [paths]
    return ValidateResult(validate_mod.run([Path(p) for p in paths], options))
