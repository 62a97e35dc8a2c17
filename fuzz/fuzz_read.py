"""Coverage-guided fuzzing of the glTF reader, the skeleton and the inspect report (atheris).

Each input is written as a .glb (or, when it starts with `{`, a .gltf) into a fresh temporary
folder, then read with every check, turned into a skeleton and reported on as `inspect` does.
A SkellodError is the expected answer to a bad file; any other exception, a hang or a crash
is a bug. Without a corpus folder, a temporary one is seeded with the self-contained sample
characters (GLB, or .gltf with data URIs), so nothing is written into the repository.

    .venv/bin/python fuzz/fuzz_read.py -max_total_time=600 -timeout=20 -rss_limit_mb=4096
"""

from __future__ import annotations

import shutil
import sys
import tempfile
from pathlib import Path

import atheris

with atheris.instrument_imports():
    from skellod_cli import inspect as inspect_mod
    from skellod_cli import skeleton
    from skellod_cli.errors import SkellodError
    from skellod_cli.gltf_io import read

ROOT = Path(__file__).resolve().parent.parent
SAMPLES = ROOT / "sample_assets"


def _self_contained(path: Path) -> bool:
    """A seed must read without its neighbours: a GLB, or a .gltf whose URIs are data URIs."""
    if path.suffix == ".glb":
        return True
    text = path.read_bytes()
    return path.suffix == ".gltf" and text.count(b'"uri"') == text.count(b'"data:')


SEEDS = sorted(p for p in SAMPLES.glob("*/*")
               if p.suffix in (".glb", ".gltf") and p.stat().st_size < 1_000_000
               and _self_contained(p))
_FOLDER = Path(tempfile.mkdtemp(prefix="skellod-fuzz-"))


def one_input(data: bytes) -> None:
    name = "fuzz.gltf" if data.lstrip()[:1] == b"{" else "fuzz.glb"
    path = _FOLDER / name
    path.write_bytes(data)
    try:
        doc = read(path, allow_compressed=True)
        if doc.json.get("skins"):
            sk = skeleton.from_gltf(doc.json, doc.name)
            inspect_mod.influence_summary(doc, sk)
        report = inspect_mod.report(path)
        inspect_mod.render(report)
        for a in range(len(doc.json.get("accessors", []))):
            if doc.has_data(a):
                doc.floats(a)
    except SkellodError:
        pass
    finally:
        path.unlink(missing_ok=True)


def _seed(folder: Path) -> None:
    """Copy the samples into an empty corpus folder, so the fuzzer starts from real files."""
    folder.mkdir(parents=True, exist_ok=True)
    if not any(folder.iterdir()):
        for sample in SEEDS:
            shutil.copy(sample, folder / sample.name)


def main() -> None:
    argv = list(sys.argv)
    corpus = [a for a in argv[1:] if not a.startswith("-")]
    if not corpus:
        corpus = [tempfile.mkdtemp(prefix="skellod-fuzz-corpus-")]
        argv.insert(1, corpus[0])
        sys.stderr.write(f"corpus: {corpus[0]}\n")
    for folder in corpus:
        _seed(Path(folder))
    atheris.Setup(argv, one_input)
    try:
        atheris.Fuzz()
    finally:
        shutil.rmtree(_FOLDER, ignore_errors=True)


if __name__ == "__main__":
    main()
