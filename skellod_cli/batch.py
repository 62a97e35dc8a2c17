"""`batch`: build a whole character library, in parallel, incrementally, over shards or a cluster.

Each character is built exactly as `build` would build it (the same BuildOptions), into the same
relative folder below the output folder. A character whose manifest shows it was built from the
same files with the same tool and options, and whose outputs are still the files recorded, is
skipped. The library can be split into shards by path, and the per-character builds can run in
local processes (a fresh one per character) or on a Dask distributed cluster; either way a
worker builds one character at a time, and results, failures and progress come back the same
way.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import time
import uuid
from dataclasses import dataclass, field
from pathlib import Path

from skellod_cli import config as config_mod
from skellod_cli.errors import SkellodError, UsageError
from skellod_cli.gltf_io.reader import SUFFIXES
from skellod_cli.ops import simplify
from skellod_cli.pipeline import BUILD_DEFAULTS, BuildOptions, recorded_options
from skellod_cli.progress import SILENT, Progress

REPORT_VERSION = 1


@dataclass(frozen=True)
class BatchOptions:
    build: BuildOptions = BUILD_DEFAULTS  # every character's build; out_dir is the library's root
    jobs: int = 0                         # characters built at once, locally; 0 = one per CPU
    force: bool = False                   # rebuild characters that are up to date
    fail_fast: bool = False               # stop at the first failure; the rest are cancelled
    shard: tuple[int, int] | None = None  # (i, n): only the i-th of n shards (1-based), by path
    scheduler: str | None = None          # Dask scheduler address; None: local processes
    report: Path | None = None            # also write the JSON report to this file


BATCH_DEFAULTS = BatchOptions()

OK, FAILED, SKIPPED, CANCELLED = "ok", "failed", "skipped", "cancelled"


@dataclass(frozen=True)
class Task:
    """One character to build: where it is, its path below the folder it was found in, and
    where its outputs go."""

    asset: Path
    root: Path | None  # the folder given, searched no higher for a profile; None: a file given
    rel: str           # forward slashes: names the character in the report and picks its shard
    out_dir: Path
    shown: str         # the path as the user would type it


@dataclass
class CharacterResult:
    file: str
    status: str                      # ok, failed, skipped (up to date), cancelled (--fail-fast)
    out_dir: str
    exit_code: int = 0
    error: str | None = None
    hint: str | None = None
    outputs: list[str] = field(default_factory=list)
    lods: list[dict] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    timings: dict[str, float] = field(default_factory=dict)  # seconds: check, build, its stages


@dataclass
class BatchResult:
    files: list[CharacterResult]
    seconds: float
    workers: int | None             # local processes; None on a Dask cluster
    shard: tuple[int, int] | None = None
    scheduler: str | None = None

    def count(self, status: str) -> int:
        return sum(1 for f in self.files if f.status == status)

    @property
    def failed(self) -> int:
        return self.count(FAILED)

    @property
    def exit_code(self) -> int:
        return 1 if self.failed else 0

    def summary(self) -> dict:
        return {"files": len(self.files), "ok": self.count(OK), "failed": self.failed,
                "skipped": self.count(SKIPPED), "cancelled": self.count(CANCELLED),
                "lods": sum(len(f.lods) for f in self.files if f.status == OK),
                "seconds": round(self.seconds, 3)}

    def to_json(self) -> dict:
        from skellod_cli import __version__

        return {
            "skellod_batch": REPORT_VERSION,
            "tool": f"skellod {__version__}",
            "shard": f"{self.shard[0]}/{self.shard[1]}" if self.shard else None,
            "scheduler": self.scheduler,
            "workers": self.workers,
            "summary": self.summary(),
            "files": [dataclasses.asdict(f) for f in self.files],
        }


# --- what to build ---------------------------------------------------------------------------


def find_tasks(paths: list[Path], out_dir: Path) -> list[Task]:
    """Every .gltf/.glb/.vrm under `paths` (files or folders), each once, sorted by path.

    A character found in folder F at F/a/b/x.glb writes to OUT/a/b/ and looks for a folder
    profile up to F; a file given by name writes to OUT/ and looks for one as `build` does.
    LOD files (`*.lod<N>.*`, `*.lods.*`) are never inputs.
    """
    found: dict[Path, Task] = {}
    for given in paths:
        given = Path(given)
        if given.is_file():
            candidates, root = [given], None
        elif given.is_dir():
            candidates = [p for p in sorted(given.rglob("*"))
                          if p.suffix.lower() in SUFFIXES and ".lod" not in p.stem and p.is_file()]
            root = Path(os.path.abspath(given))
        else:
            raise UsageError(f"{given}: no such file or folder")
        for path in candidates:
            rel = path.relative_to(given).as_posix() if root is not None else path.name
            asset = Path(os.path.abspath(path))
            found.setdefault(asset, Task(asset=asset, root=root, rel=rel,
                                         out_dir=Path(out_dir) / Path(rel).parent,
                                         shown=str(path)))
    return sorted(found.values(), key=lambda t: (t.rel, str(t.asset)))


def parse_shard(text: str) -> tuple[int, int]:
    """'I/N' -> (I, N) with 1 <= I <= N."""
    try:
        i, n = (int(x) for x in text.split("/"))
    except ValueError:
        raise UsageError(f"--shard takes I/N, such as 1/4, not '{text}'") from None
    if not 1 <= i <= n:
        raise UsageError(f"--shard {text}: I must be from 1 to N")
    return i, n


def in_shard(rel: str, shard: tuple[int, int]) -> bool:
    """Whether the character at `rel` belongs to shard (i, n).

    A hash of the path alone decides, so a character keeps its shard when others are added
    or removed, and every machine of a build farm agrees without talking to the others.
    """
    i, n = shard
    digest = hashlib.sha256(rel.encode("utf-8")).digest()
    return int.from_bytes(digest[:8], "big") % n == i - 1


def options_for(task: Task, build: BuildOptions) -> BuildOptions:
    """The build options of one character: its own output folder, profiles searched up to the
    folder it was found in (for a file given by name, up to the filesystem root)."""
    return dataclasses.replace(build, out_dir=task.out_dir, profile_root=task.root)


# --- incremental -----------------------------------------------------------------------------


def up_to_date(task: Task, options: BuildOptions) -> dict | None:
    """The character's manifest when it records this input, sidecar and folder profile, this
    tool and these options, and every output it lists is still the file it wrote; else None."""
    from skellod_cli import __version__
    from skellod_cli.manifest import relative, sha256_file

    try:
        manifest = json.loads((task.out_dir / f"{task.asset.stem}.skellod.json").read_text())
        record = manifest["build"]
        if (record["tool"] != f"skellod {__version__}"
                or record["options"] != recorded_options(options)
                or manifest["input"]["sha256"] != sha256_file(task.asset)):
            return None
        # "auto" simplifies with whichever core is installed: another one makes other meshes
        backend = (manifest.get("mesh_report") or {}).get("backend")
        if backend and options.simplifier == "auto" and backend != simplify.auto_backend():
            return None
        folder = task.asset.parent
        sources = {s["file"]: s["sha256"] for s in record["sources"]}
        # a sidecar or profile that appeared since the build must be read
        configs = [options.importance] if options.importance is not None else [
            config_mod.sidecar_for(task.asset), config_mod.find_profile(task.asset, task.root)]
        if any(p is not None and Path(p).exists() and relative(Path(p), folder) not in sources
               for p in configs):
            return None
        for name, digest in sources.items():
            path = folder / name
            if (sha256_file(path) if path.is_file() else None) != digest:
                return None
        if all(sha256_file(task.out_dir / o["file"]) == o["sha256"] for o in record["outputs"]):
            return manifest
    except (OSError, ValueError, KeyError, TypeError):
        pass  # no manifest, one from an older version, or outputs gone: build
    return None


# --- one character ---------------------------------------------------------------------------


def build_one(task: Task, options: BuildOptions) -> CharacterResult:
    """Build one character; every failure becomes a result, never an exception."""
    from skellod_cli.pipeline import build

    result = CharacterResult(file=task.shown, status=OK, out_dir=str(task.out_dir))
    started = time.perf_counter()
    try:
        built = build(task.asset, options)
    except SkellodError as exc:
        result.status, result.exit_code, result.error, result.hint = (
            FAILED, exc.exit_code, exc.line(), exc.hint)
    except Exception as exc:  # a bug on one file must not lose the rest of the library
        result.status, result.exit_code = FAILED, 70
        result.error = f"skellod: internal error: {task.asset.name}: {type(exc).__name__}: {exc}"
    else:
        result.outputs = [str(p) for p in built.files]
        result.lods = [_lod_stats(lod) for lod in built.manifest["lods"]]
        result.warnings = built.warnings
        result.timings.update({stage: round(s, 3) for stage, s in built.timings.items()})
    result.timings["build"] = round(time.perf_counter() - started, 3)
    return result


def _lod_stats(lod: dict) -> dict:
    keys = ("level", "file", "bones", "triangles", "vertices", "max_influences", "bytes",
            "max_error", "error", "error_rel", "error_bones_rel", "error_mesh_rel")
    return {k: lod[k] for k in keys if k in lod}


# --- the library -----------------------------------------------------------------------------


def run(paths: list[Path], options: BatchOptions = BATCH_DEFAULTS,
        progress: Progress = SILENT) -> BatchResult:
    """Build every character found under `paths` that is in the shard and not up to date.

    Results come in the order of the characters' paths, whatever order they finished in.
    """
    started = time.perf_counter()
    if options.jobs < 0:
        raise UsageError(f"jobs must be 0 (one per CPU) or more, not {options.jobs}")
    tasks = find_tasks(paths, options.build.out_dir)
    if not tasks:
        raise UsageError("no .gltf, .glb or .vrm files found")
    if options.shard is not None:
        tasks = [t for t in tasks if in_shard(t.rel, options.shard)]
    results: dict[Task, CharacterResult] = _clashes(tasks)
    todo: list[Task] = []
    checks: dict[Task, float] = {}
    progress.task("building", len(tasks))
    for task in tasks:
        if task in results:
            progress.advance(1, task.rel)
            continue
        checked = time.perf_counter()
        current = None if options.force else up_to_date(task, options_for(task, options.build))
        checks[task] = round(time.perf_counter() - checked, 3)
        if current is not None:
            results[task] = CharacterResult(
                file=task.shown, status=SKIPPED, out_dir=str(task.out_dir),
                outputs=[str(task.out_dir / o["file"]) for o in current["build"]["outputs"]]
                + [str(task.out_dir / f"{task.asset.stem}.skellod.json")],
                lods=[_lod_stats(lod) for lod in current["lods"]])
            progress.advance(1, task.rel)
        else:
            todo.append(task)
    failed = sum(r.status == FAILED for r in results.values())
    if failed and options.fail_fast:
        todo = []  # a clash found before any build is the first failure
    workers = None if options.scheduler else min(len(todo), _cpus(options.jobs)) or 1
    if options.scheduler:
        runner = _on_cluster
    elif len(todo) > 1:
        runner = _in_processes
    else:
        runner = _in_order
    for task, result in runner(todo, options, workers):
        if result is None:  # started: name it while it builds
            progress.advance(0, f"{failed} failed  {task.rel}" if failed else task.rel)
            continue
        results[task] = result
        failed += result.status == FAILED
        progress.advance(1 if result.status != CANCELLED else 0,
                         f"{failed} failed  {task.rel}" if failed else task.rel)
    progress.done()
    for task in tasks:  # not reached after --fail-fast
        results.setdefault(task, CharacterResult(file=task.shown, status=CANCELLED,
                                                 out_dir=str(task.out_dir)))
    for task, seconds in checks.items():
        results[task].timings = {"check": seconds, **results[task].timings}
    result = BatchResult(files=[results[t] for t in tasks], seconds=time.perf_counter() - started,
                         workers=workers, shard=options.shard, scheduler=options.scheduler)
    if options.report is not None:
        write_report(result, Path(options.report))
    return result


def _clashes(tasks: list[Task]) -> dict[Task, CharacterResult]:
    """Failures for characters whose outputs would overwrite those of one found before
    (Fox.glb and Fox.gltf in one folder, or a.glb in two folders given)."""
    first: dict[tuple[Path, str], Task] = {}
    out = {}
    for task in tasks:
        other = first.setdefault((task.out_dir, task.asset.stem), task)
        if other is not task:
            out[task] = CharacterResult(
                file=task.shown, status=FAILED, out_dir=str(task.out_dir), exit_code=2,
                error=f"skellod: error: {task.asset.name}: its outputs would replace those of "
                      f"{other.shown} in {task.out_dir}",
                hint="give each character its own name or folder")
    return out


def write_report(result: BatchResult, path: Path) -> None:
    from skellod_cli.gltf_io.atomic import write_files

    write_files([(path, (json.dumps(result.to_json(), indent=2) + "\n").encode())])


def _cpus(jobs: int) -> int:
    if jobs:
        return jobs
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def _in_order(todo: list[Task], options: BatchOptions, workers: int | None):
    """Builds in this process. Yields (task, None) when a build starts and (task, result)
    when it ends; every runner does, the cluster's without the starts."""
    for task in todo:
        yield task, None
        result = build_one(task, options_for(task, options.build))
        yield task, result
        if result.status == FAILED and options.fail_fast:
            return


def _in_processes(todo: list[Task], options: BatchOptions, workers: int | None):
    """Builds each character in a process of its own, `workers` at a time.

    A fresh process per character starts from this process's small heap (imports done), so a
    worker peaks at one build's memory however many characters came before, and a crash
    (out of memory, a fault in native code) fails one character, not the batch.
    """
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

    pending = largest_first(todo) if workers > 1 else list(todo)
    running: dict = {}
    try:
        while pending or running:
            while pending and len(running) < workers:
                task = pending.pop(0)
                pool = ProcessPoolExecutor(max_workers=1)
                running[pool.submit(build_one, task, options_for(task, options.build))] = (
                    task, pool)
                yield task, None
            finished, _ = wait(running, return_when=FIRST_COMPLETED)
            for future in finished:
                task, pool = running.pop(future)
                pool.shutdown(wait=True)
                try:
                    result = future.result()
                except Exception as exc:  # the process died: killed, out of memory, a crash
                    result = _lost(task, f"its build process ended: {type(exc).__name__}: {exc}")
                yield task, result
                if result.status == FAILED and options.fail_fast:
                    pending = []  # those running finish; their outputs are complete
    finally:
        for _, pool in running.values():
            pool.shutdown(wait=True, cancel_futures=True)


def _lost(task: Task, why: str) -> CharacterResult:
    return CharacterResult(file=task.shown, status=FAILED, out_dir=str(task.out_dir),
                           exit_code=70, error=f"skellod: error: {task.asset.name}: {why}")


def largest_first(todo: list[Task]) -> list[Task]:
    """The tasks by decreasing size on disk (a .gltf with the .bin files beside it), so the
    longest builds start first and do not leave the other workers idle at the end."""
    def size(task: Task) -> int:
        try:
            total = task.asset.stat().st_size
            if task.asset.suffix.lower() == ".gltf":
                total += sum(p.stat().st_size for p in task.asset.parent.glob("*.bin"))
            return total
        except OSError:
            return 0

    return sorted(todo, key=lambda t: (-size(t), t.rel))


def _on_cluster(todo: list[Task], options: BatchOptions, workers: int | None):
    try:
        from distributed import Client, as_completed
    except ImportError:
        raise UsageError("--scheduler needs Dask distributed",
                         hint="pip install 'skellod[dask]'") from None
    try:
        client = Client(options.scheduler, timeout=30, set_as_default=False)
    except (OSError, TimeoutError) as exc:
        raise UsageError(f"cannot reach the Dask scheduler at {options.scheduler}: {exc}",
                         hint="start one with `dask scheduler` and workers with "
                              "`dask worker ADDRESS --nthreads 1`") from None
    run_id = uuid.uuid4().hex[:12]  # keys unique per run: a cluster may serve several
    with client:
        futures = {client.submit(build_one, t, options_for(t, options.build), pure=False,
                                 key=f"skellod-build-{run_id}-{i}-{t.rel}", priority=-i): t
                   for i, t in enumerate(largest_first(todo))}
        stopping = False
        for future in as_completed(list(futures), loop=client.loop):
            task = futures[future]
            if future.cancelled():
                continue
            try:
                result = future.result()
            except Exception as exc:  # the worker died or the task could not run
                result = _lost(task, f"the cluster could not build it: {type(exc).__name__}: "
                                     f"{exc}")
            yield task, result
            if result.status == FAILED and options.fail_fast and not stopping:
                stopping = True
                client.cancel([f for f in futures if not f.done()])


# --- the summary -----------------------------------------------------------------------------


def render(result: BatchResult, out_dir: Path) -> str:
    """The summary table: characters, LODs and time per status, then one line."""
    rows = [("built", OK), ("up to date", SKIPPED), ("failed", FAILED), ("cancelled", CANCELLED)]
    lines = [f"{'':<12}{'characters':>12}{'LODs':>8}{'time':>10}"]
    for label, status in rows:
        files = [f for f in result.files if f.status == status]
        if not files and status == CANCELLED:
            continue
        lods = sum(len(f.lods) for f in files)
        seconds = sum(f.timings.get("build", 0.0) + f.timings.get("check", 0.0) for f in files)
        lines.append(f"{label:<12}{len(files):>12}{lods:>8}{seconds:>9.1f}s")
    s = result.summary()
    where = f" (shard {result.shard[0]}/{result.shard[1]})" if result.shard else ""
    workers = f"on {result.scheduler}" if result.scheduler else f"{result.workers} worker(s)"
    lines.append(f"{s['ok']} of {s['files']} character(s) built into {out_dir}{where}, "
                 f"{s['skipped']} up to date, {s['failed']} failed; {s['seconds']:.1f}s with "
                 f"{workers}")
    return "\n".join(lines) + "\n"
