"""Shared fixtures: the real sample characters, sidecars, and the Khronos glTF-Validator."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parent.parent
SAMPLES = ROOT / "sample_assets"
VALIDATOR = ROOT / "tools" / "gltf_validate.js"

# Every third-party skinned character in sample_assets/ (read-only: tests write to tmp_path).
# The procedural humanoid has tests of its own.
SAMPLE_FILES = sorted(p for p in SAMPLES.glob("*/*") if p.suffix in (".glb", ".gltf", ".vrm")
                      and p.parent.name != "humanoid")
ANIMATED = [p for p in SAMPLE_FILES if p.stem not in ("skin-multiple-sets", "SimpleSkin")]


def sample(name: str) -> Path:
    """Path of a sample asset by file name."""
    for p in SAMPLE_FILES:
        if p.name == name:
            return p
    raise FileNotFoundError(name)


def distinct_sidecar(asset: Path, folder: Path, lods=("50%", "25%"), influences=(4, 2),
                     seed: int = 7) -> Path:
    """A sidecar giving every joint a different importance (by node token), with LODs."""
    from skellod_cli import skeleton
    from skellod_cli.gltf_io import read

    doc = read(asset)
    sk = skeleton.from_gltf(doc.json, doc.name)
    values = np.random.default_rng(seed).permutation(len(sk)) + 1
    lines = ["skellod: 1", "importance:"]
    lines += [f'  "#{int(n)}": {int(v)}' for n, v in zip(sk.nodes, values)]
    lines.append("lods:")
    for bones, inf in zip(lods, influences):
        lines += [f'  - bones: "{bones}"', f"    max_influences: {inf}"]
    path = folder / f"{asset.stem}.skellod.yaml"
    path.write_text("\n".join(lines) + "\n")
    return path


def validate_files(paths) -> list[dict]:
    """Khronos glTF-Validator reports, one per file."""
    paths = [str(p) for p in paths]
    if not paths:
        return []
    result = subprocess.run(["node", str(VALIDATOR), *paths], capture_output=True, text=True,
                            cwd=ROOT, timeout=600)
    assert result.returncode == 0, result.stderr
    return [json.loads(line) for line in result.stdout.splitlines()]


def error_codes(report: dict) -> dict[str, int]:
    counts: dict[str, int] = {}
    for m in report.get("messages", []):
        if m["severity"] == 0:
            counts[m["code"]] = counts.get(m["code"], 0) + 1
    return counts


@pytest.fixture(scope="session")
def input_validation():
    """Validator error codes of every sample input, computed once."""
    reports = validate_files(SAMPLE_FILES)
    return {Path(r["file"]).name: error_codes(r) for r in reports}
