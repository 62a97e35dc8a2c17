"""The wheel: what it holds, and that it installs and builds a character in a fresh venv."""

from __future__ import annotations

import ast
import email
import importlib.metadata
import json
import os
import re
import shutil
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

import pytest
from conftest import ROOT, SAMPLES

pytestmark = pytest.mark.packaging

PACKAGE = "skellod_cli"
PACKAGES = (PACKAGE, "skellod")  # the implementation and the public API
NETWORK_MODULES = {"socket", "ssl", "urllib", "http", "ftplib", "smtplib", "requests", "httpx",
                   "urllib3", "aiohttp"}
# refuses any connection or name lookup in the process it runs in
NO_NETWORK = """
import sys
def refuse(event, args):
    if event in ("socket.connect", "socket.getaddrinfo", "socket.gethostbyname", "urllib.Request"):
        raise RuntimeError(f"network access: {event} {args!r}")
sys.addaudithook(refuse)
from skellod_cli.cli import main
main(sys.argv[1:])
"""


def _setuptools_is_new_enough() -> bool:
    try:
        return int(importlib.metadata.version("setuptools").split(".")[0]) >= 77
    except importlib.metadata.PackageNotFoundError:
        return False


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> tuple[Path, str]:
    """(the wheel built from a copy of the sources, pip's output)."""
    tmp = tmp_path_factory.mktemp("wheel")
    src = tmp / "src"
    src.mkdir()
    for name in ("pyproject.toml", "README.md", "LICENSE"):
        shutil.copy(ROOT / name, src / name)
    for package in PACKAGES:
        shutil.copytree(ROOT / package, src / package,
                        ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
    command = [sys.executable, "-m", "pip", "wheel", "-v", "--no-deps", "-w", str(tmp / "dist"),
               str(src)]
    if _setuptools_is_new_enough():
        command.insert(4, "--no-build-isolation")  # no download: the venv's setuptools builds it
    run = subprocess.run(command, capture_output=True, text=True, timeout=600)
    assert run.returncode == 0, run.stdout[-3000:] + run.stderr[-3000:]
    (built,) = (tmp / "dist").glob("skellod-*.whl")
    return built, run.stdout + run.stderr


def test_wheel_builds_without_packaging_warnings(wheel):
    _, log = wheel
    # pip turns byte-compiling off while it builds: that notice is not about the project
    warnings = [ln for ln in log.splitlines()
                if "warn" in ln.lower() and "byte-compiling is disabled" not in ln]
    assert not warnings


def test_wheel_holds_only_the_package_and_its_licence(wheel):
    path, _ = wheel
    with zipfile.ZipFile(path) as z:
        names = z.namelist()
        (info,) = {n.split("/")[0] for n in names if n.split("/")[0].endswith(".dist-info")}
        metadata = email.message_from_bytes(z.read(f"{info}/METADATA"))
        entry_points = z.read(f"{info}/entry_points.txt").decode()
    assert {n.split("/")[0] for n in names} == {*PACKAGES, info}
    sources = {p.relative_to(ROOT).as_posix() for package in PACKAGES
               for p in (ROOT / package).rglob("*.py")}
    assert sources == {n for n in names if n.endswith(".py")}
    assert f"{info}/licenses/LICENSE" in names
    assert metadata["License-Expression"] == "MIT"
    assert "skellod = skellod_cli.cli:main" in entry_points
    assert metadata["Requires-Python"] == ">=3.10"


def test_package_has_no_network_code():
    """No module of the package imports anything that could download at run time."""
    found = []
    for path in sorted((ROOT / PACKAGE).rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            names = ([a.name for a in node.names] if isinstance(node, ast.Import)
                     else [node.module or ""] if isinstance(node, ast.ImportFrom) else [])
            found += [f"{path.name}: {n}" for n in names
                      if n.split(".")[0] in NETWORK_MODULES and n != "urllib.parse"]
    assert not found


def _third_party_imports() -> set[str]:
    names = set()
    for path in (ROOT / PACKAGE).rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                names |= {a.name.split(".")[0] for a in node.names}
            elif isinstance(node, ast.ImportFrom) and not node.level:
                names.add((node.module or "").split(".")[0])
    return {n for n in names if n and n not in sys.stdlib_module_names and n != PACKAGE}


def _canonical(name: str) -> str:
    return re.sub(r"[-_.]+", "-", name).lower()


def test_every_import_is_a_declared_dependency(wheel):
    """What the package imports is what the wheel asks pip for (plainly or in an extra), so a
    clean install has it."""
    path, _ = wheel
    with zipfile.ZipFile(path) as z:
        (info,) = {n.split("/")[0] for n in z.namelist() if n.split("/")[0].endswith(".dist-info")}
        metadata = email.message_from_bytes(z.read(f"{info}/METADATA"))
    declared = {_canonical(re.match(r"[A-Za-z0-9_.-]+", r).group())
                for r in metadata.get_all("Requires-Dist")}
    providers = importlib.metadata.packages_distributions()
    undeclared = {n: providers.get(n) for n in _third_party_imports()
                  if not {_canonical(d) for d in providers.get(n, [])} & declared}
    assert not undeclared


def _venv_with_wheel(tmp: Path, wheel: Path) -> Path:
    """A new venv holding the wheel; its dependencies are this environment's, by a .pth line,
    so nothing is downloaded (and this environment's own skellod stays out of sight: the
    folder a .pth line adds is not scanned for .pth files of its own)."""
    venv = tmp / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True,
                   timeout=300)
    python = venv / "bin" / "python"
    subprocess.run([sys.executable, "-m", "pip", "--python", str(python), "install", "--quiet",
                    "--no-deps", "--no-index", str(wheel)], check=True, timeout=300)
    site = subprocess.run([str(python), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                          capture_output=True, text=True, check=True).stdout.strip()
    ours = {sysconfig.get_paths()["purelib"], sysconfig.get_paths()["platlib"]}
    (Path(site) / "_skellod_test_deps.pth").write_text("\n".join(sorted(ours)) + "\n")
    return venv


def test_wheel_installs_in_a_fresh_venv_and_builds(wheel, tmp_path):
    venv = _venv_with_wheel(tmp_path, wheel[0])
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME")}
    where = subprocess.run([str(venv / "bin" / "python"), "-c",
                            "import skellod_cli; print(skellod_cli.__file__)"],
                           capture_output=True, text=True, env=env, cwd=tmp_path, check=True)
    assert Path(where.stdout.strip()).is_relative_to(venv), where.stdout
    version = subprocess.run([str(venv / "bin" / "skellod"), "--version"], capture_output=True,
                             text=True, env=env, cwd=tmp_path)
    assert version.returncode == 0 and "0.1.0" in version.stdout, version.stderr
    asset = SAMPLES / "humanoid" / "humanoid.glb"
    out = tmp_path / "out"
    run = subprocess.run([str(venv / "bin" / "python"), "-c", NO_NETWORK, "build", str(asset),
                          "-o", str(out), "--json"],
                         capture_output=True, text=True, env=env, cwd=tmp_path, timeout=600)
    assert run.returncode == 0, run.stderr
    report = json.loads(run.stdout)
    assert len(report["lods"]) > 1
    for lod in report["lods"]:
        assert (out / lod["file"]).stat().st_size > 0
    assert (out / "humanoid.skellod.json").exists()
