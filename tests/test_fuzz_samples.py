"""Property-based fuzzing of the real sample characters: bit flips, truncation, JSON fields.

Each example mutates one sample (read in place, written mutated into a temporary folder) and
runs inspect, validate and build in-process. Whatever the mutation, every command must exit
0-3 (never 70), print no traceback, explain a failure in a `skellod: error:` line, open
nothing outside the asset folder, leave no temporary file, and write its outputs completely
or not at all. Derandomized, so CI sees the same examples every run.
"""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path

import glb
import hostile_corpus as hc
import pytest
from conftest import SAMPLES
from hostile_harness import leftovers, run_cli, snapshot, watching
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

# Small samples, so that a build per example stays cheap; (folder, input, its resource files).
FUZZ_SAMPLES = [
    ("Khronos_SimpleSkin", "SimpleSkin.gltf", ()),
    ("Khronos_RiggedSimple_glb", "RiggedSimple.glb", ()),
    ("Magnum_SkinMultipleSets", "skin-multiple-sets.gltf", ("skin-multiple-sets.bin",)),
    ("Khronos_Fox_glb", "Fox.glb", ()),
]
HOSTILE_VALUES = [-1, 0, 1, 3, 2**31, 2**32 + 1, 2**53 + 1, 2**64 - 1, -2**63, 0.5, 1e308,
                  -1e308, True, False, None, "", "x", "../outside/secret.bin", "/etc/passwd",
                  "file:///etc/passwd", "%2e%2e/outside/secret.bin", [], [0], [-1], [1e308] * 16,
                  {}, {"a": 1}, [[[]]], "data:application/octet-stream;base64,AAAA"]
# SKELLOD_FUZZ_EXAMPLES raises the count for a longer local hunt; CI keeps the default.
FUZZ = settings(max_examples=int(os.environ.get("SKELLOD_FUZZ_EXAMPLES", "150")), deadline=None,
                derandomize=os.environ.get("SKELLOD_FUZZ_RANDOM") is None, database=None,
                suppress_health_check=[HealthCheck.function_scoped_fixture,
                                       HealthCheck.too_slow, HealthCheck.data_too_large])
COMMANDS = ("inspect", "validate", "build")


def _sample(index: int) -> tuple[str, bytes, dict[str, bytes]]:
    folder, name, extra = FUZZ_SAMPLES[index]
    base = SAMPLES / folder
    return name, (base / name).read_bytes(), {n: (base / n).read_bytes() for n in extra}


def _split(data: bytes) -> tuple[dict, bytes | None, bool]:
    """(JSON, BIN chunk, is GLB) of a sample."""
    if data[:4] == b"glTF":
        return *glb.unpack(data), True
    return json.loads(data), None, False


def _slots(tree) -> list[tuple[object, object]]:
    """(container, key) of every value in the JSON tree, iteratively, data URIs left out."""
    out, stack = [], [tree]
    while stack and len(out) < 20000:
        node = stack.pop()
        items = node.items() if isinstance(node, dict) else enumerate(node)
        for key, value in items:
            if isinstance(value, str) and value.startswith("data:"):
                continue
            out.append((node, key))
            if isinstance(value, (dict, list)):
                stack.append(value)
    return out


def _run_all(name: str, data: bytes, extra: dict[str, bytes], capsys,
             count: bool = True) -> None:
    with tempfile.TemporaryDirectory() as tmp_dir:
        tmp = Path(tmp_dir)
        asset = tmp / "root" / "asset"
        asset.mkdir(parents=True)
        outside = tmp / "root" / "outside"
        outside.mkdir()
        (outside / "secret.bin").write_bytes(b"S" * 4096)
        (asset / name).write_bytes(data)
        for n, content in extra.items():
            (asset / n).write_bytes(content)
        before = snapshot(asset)
        for command in COMMANDS:
            out = tmp / f"out-{command}"
            args = {"inspect": ["inspect", asset / name, "--json"],
                    "validate": ["validate", asset / name, "--format", "json"],
                    "build": ["build", asset / name, "-o", out]}[command]
            with watching(outside) as opened:
                code, stdout, stderr = run_cli(capsys, *args)
            where = f"{command} exit {code}: {stderr[-1500:]}"
            if count:
                event(f"{command} exit {code}")  # shown by --hypothesis-show-statistics
            assert code in ((0, 1, 2) if command == "validate" else (0, 2, 3)), where
            assert "Traceback" not in stderr, where
            if code and command != "validate":
                assert "skellod: error: " in stderr, where
            if command != "build":
                json.loads(stdout) if code == 0 or command == "validate" else None
            assert not opened, f"{where}: opened {opened[:3]}"
            assert not leftovers(tmp), where
            if command == "build":
                written = sorted(p.name for p in out.rglob("*")) if out.exists() else []
                stem = Path(name).stem
                if code == 0:
                    assert f"{stem}.skellod.json" in written, where
                else:
                    assert written == [], where
        assert snapshot(asset) == before


@FUZZ
@given(sample=st.integers(0, len(FUZZ_SAMPLES) - 1),
       flips=st.lists(st.tuples(st.floats(0, 1), st.integers(0, 7)), min_size=1, max_size=6),
       head_bias=st.booleans())
def test_bit_flips(sample, flips, head_bias, capsys):
    name, data, extra = _sample(sample)
    buf = bytearray(data)
    # most structure sits in the first kilobytes (GLB header, JSON): flip there half the time
    span = min(len(buf), 4096) if head_bias else len(buf)
    for where, bit in flips:
        buf[min(int(where * span), len(buf) - 1)] ^= 1 << bit
    _run_all(name, bytes(buf), extra, capsys)


@FUZZ
@given(sample=st.integers(0, len(FUZZ_SAMPLES) - 1), cut=st.floats(0, 1),
       pad=st.sampled_from([b"", b"\0" * 4, b"glTF", b"{"]))
def test_truncation(sample, cut, pad, capsys):
    name, data, extra = _sample(sample)
    _run_all(name, data[:int(cut * len(data))] + pad, extra, capsys)


@FUZZ
@given(sample=st.integers(0, len(FUZZ_SAMPLES) - 1), slot=st.integers(0, 10**6),
       action=st.sampled_from(["replace", "delete", "wrap"]),
       value=st.sampled_from(HOSTILE_VALUES))
def test_json_field_mutation(sample, slot, action, value, capsys):
    name, data, extra = _sample(sample)
    gltf, binary, is_glb = _split(data)
    slots = _slots(gltf)
    container, key = slots[slot % len(slots)]
    if action == "delete" and isinstance(container, dict):
        del container[key]
    elif action == "wrap":
        container[key] = [container[key]]
    else:
        container[key] = value
    mutated = hc.glb(gltf, binary) if is_glb else json.dumps(gltf).encode()
    _run_all(name, mutated, extra, capsys)


@FUZZ
@given(sample=st.integers(0, len(FUZZ_SAMPLES) - 1),
       edits=st.lists(st.tuples(st.integers(0, 10**6), st.sampled_from("0123456789-")),
                      min_size=1, max_size=4))
def test_digit_mutation(sample, edits, capsys):
    """Digits of the JSON changed to other digits: the syntax stays valid, so every index,
    count, offset and length check is reached."""
    name, data, extra = _sample(sample)
    gltf, binary, is_glb = _split(data)
    text = bytearray(json.dumps(gltf, separators=(",", ":")).encode())
    digits = [i for i, c in enumerate(text) if 48 <= c <= 57]
    for pick, digit in edits:
        text[digits[pick % len(digits)]] = ord(digit)
    try:
        mutated_json = json.loads(text)
    except ValueError:
        return  # a '-' inside a number: not the point of this test
    mutated = hc.glb(mutated_json, binary) if is_glb else json.dumps(mutated_json).encode()
    _run_all(name, mutated, extra, capsys)


@pytest.mark.parametrize("sample", range(len(FUZZ_SAMPLES)),
                         ids=[s[1] for s in FUZZ_SAMPLES])
def test_unmutated_samples_pass_the_same_checks(sample, capsys):
    """The oracle itself: the real samples go through every command cleanly."""
    name, data, extra = _sample(sample)
    _run_all(name, data, extra, capsys, count=False)
