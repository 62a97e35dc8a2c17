"""Writing output files all-or-nothing: temporary files in the target folder, then renames.

SIGINT and SIGTERM are deferred while temporary files are created or renamed into place, so
an interrupt either comes before any output exists (every temporary file is removed) or the
renames are undone. Either way an interrupted run leaves nothing behind: no `*.tmp`, no half
set of outputs, and earlier outputs at the same paths are restored.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import signal
import tempfile
import threading
from collections.abc import Iterable
from pathlib import Path

from skellod_cli.errors import UsageError, WriteError

_UMASK = os.umask(0)
os.umask(_UMASK)
_HELD = {signal.SIGINT, signal.SIGTERM}


@contextlib.contextmanager
def _signals_held():
    """Defer SIGINT/SIGTERM in this block; yields a function telling whether one arrived.

    Python runs signal handlers in the main thread whichever thread the kernel picked (numpy's
    BLAS threads included), so the handlers are swapped for one that only records; when the
    block ends the old handlers return and a recorded signal is raised again for them. Off
    the main thread handlers cannot be set, and nothing is held.
    """
    if threading.current_thread() is not threading.main_thread():
        yield lambda: False
        return
    caught: list[int] = []

    def record(signum, frame):
        caught.append(signum)

    old = {s: signal.signal(s, record) for s in _HELD}
    try:
        yield lambda: bool(caught)
    finally:
        for s, handler in old.items():
            signal.signal(s, handler if handler is not None else signal.SIG_DFL)
        if caught:
            signal.raise_signal(caught[0])


def write_files(files: list[tuple[Path, bytes]], inputs: Iterable[Path] = ()) -> None:
    """Write every (path, bytes) or none of them.

    Each file goes to a temporary file beside its target first; only when all are on disk are
    they renamed into place, so an error or an interrupt leaves no partial output behind.
    A target that is one of `inputs` (the same file, also through a link) is refused (exit 2).
    """
    _refuse_inputs([p for p, _ in files], inputs)
    for path, _ in files:
        _refuse_folder(path)
    with Staging(inputs) as stage:
        for path, data in files:
            stage.write(path, [data])
        stage.commit()


class Staging:
    """Files written one by one to temporary files beside their targets, as they are made,
    and renamed into place together by `commit`; leaving the block without a commit (an
    error, an interrupt) removes them. So a big output never waits in memory for the others.

        with Staging(inputs) as stage:
            size, digest = stage.write(path, chunks)   # chunks: bytes-like pieces of the file
            stage.commit()
    """

    def __init__(self, inputs: Iterable[Path] = ()):
        self.inputs = list(inputs)
        self.temps: list[tuple[str, Path]] = []

    def __enter__(self) -> Staging:
        return self

    def __exit__(self, *exc) -> bool:
        self.discard()
        return False

    def write(self, path: Path, chunks: Iterable) -> tuple[int, str]:
        """Write the bytes-like `chunks`, in order, as the file `path` will hold them; returns
        its size and SHA-256 (hex). Refuses an input and a folder in the way (nothing is left)."""
        _refuse_inputs([path], self.inputs)
        _refuse_folder(path)
        folder = path.parent
        try:
            folder.mkdir(parents=True, exist_ok=True)
            with _signals_held():  # a temporary file is never created without being tracked
                fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=folder)
                self.temps.append((tmp, path))
        except OSError as exc:
            raise WriteError(f"cannot write to {folder}: {exc.strerror}", str(path)) from None
        digest, size = hashlib.sha256(), 0
        try:
            fh = os.fdopen(fd, "wb")  # owns the descriptor from here, closed whatever happens
            with fh:
                os.chmod(tmp, 0o666 & ~_UMASK)  # mkstemp makes 0600; outputs get the usual mode
                for chunk in chunks:
                    fh.write(chunk)
                    digest.update(chunk)
                    size += memoryview(chunk).nbytes
        except OSError as exc:
            raise WriteError(f"cannot write: {exc.strerror}", str(path)) from None
        return size, digest.hexdigest()

    def commit(self) -> None:
        """Rename every file written into place, all or none (then the error is raised)."""
        done = None
        try:
            with _signals_held() as interrupted:
                done = _commit(self.temps, interrupted)
                self.temps = []
        except KeyboardInterrupt:
            # held back during the renames, delivered as the block ends: undo them after all
            if done is not None:
                with _signals_held():
                    _undo(done)
            raise
        for _, backup in done:
            if backup:
                with contextlib.suppress(OSError):
                    os.unlink(backup)

    def discard(self) -> None:
        """Remove the temporary files not committed."""
        with _signals_held():
            for tmp, _ in self.temps:
                try:
                    os.unlink(tmp)
                except OSError:
                    pass
            self.temps = []


def _refuse_folder(path: Path) -> None:
    if path.is_dir():
        raise WriteError("cannot write: a folder of that name exists", str(path))


def _commit(temps: list[tuple[str, Path]], interrupted) -> list[tuple[Path, str | None]]:
    """Rename every temporary file into place; on a failure or an interrupt, undo them all.

    An existing target is first linked to a backup name, so undoing restores it. Returns
    (target, backup) pairs; the caller removes the backups once the renames stand.
    """
    done: list[tuple[Path, str | None]] = []
    path = temps[0][1] if temps else Path()
    try:
        for tmp, path in temps:
            backup = None
            if os.path.lexists(path):
                backup = _backup(path)
            try:
                os.replace(tmp, path)
            except OSError:
                if backup:  # put back what a rename-backup moved away; drop a link-backup
                    _undo([(path, backup)] if not os.path.lexists(path) else [])
                    with contextlib.suppress(OSError):
                        os.unlink(backup)
                raise
            done.append((path, backup))
            if interrupted():
                raise KeyboardInterrupt
    except OSError as exc:
        _undo(done)
        raise WriteError(f"cannot write: {exc.strerror}", str(path)) from None
    except KeyboardInterrupt:
        _undo(done)
        raise
    return done


def _backup(path: Path) -> str:
    """Keep what `path` holds under a temporary name: a hard link, or a rename where links fail."""
    backup = tempfile.mktemp(prefix=f".{path.name}.", suffix=".bak.tmp", dir=path.parent)
    try:
        os.link(path, backup, follow_symlinks=False)
    except OSError:
        os.rename(path, backup)  # file systems without hard links
    return backup


def _undo(done: list[tuple[Path, str | None]]) -> None:
    for path, backup in reversed(done):
        with contextlib.suppress(OSError):
            if backup:
                os.replace(backup, path)
            else:
                os.unlink(path)


def _refuse_inputs(targets: list[Path], inputs: Iterable[Path]) -> None:
    """An output must never replace a file the command read."""
    protected = set()
    for p in inputs:
        protected.add(_entry(Path(p)))
        protected.add(Path(os.path.realpath(p)))
    for target in targets:
        if _entry(target) in protected or Path(os.path.realpath(target)) in protected:
            raise UsageError(f"output {target} would overwrite an input file",
                             hint="choose another output folder with -o")


def _entry(path: Path) -> Path:
    """The directory entry a path names: its folder resolved, its last component kept."""
    return Path(os.path.realpath(path.parent)) / path.name
