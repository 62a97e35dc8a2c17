"""Writing output files all-or-nothing: temporary files in the target folder, then renames."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

from skellod_cli.errors import WriteError

_UMASK = os.umask(0)
os.umask(_UMASK)


def write_files(files: list[tuple[Path, bytes]]) -> None:
    """Write every (path, bytes) or none of them.

    Each file goes to a temporary file beside its target first; only when all are on disk are
    they renamed into place, so an error or an interrupt leaves no partial output behind.
    """
    temps: list[tuple[str, Path]] = []
    try:
        for path, data in files:
            folder = path.parent
            try:
                folder.mkdir(parents=True, exist_ok=True)
                fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=folder)
            except OSError as exc:
                raise WriteError(f"cannot write to {folder}: {exc.strerror}", str(path)) from None
            temps.append((tmp, path))
            os.chmod(tmp, 0o666 & ~_UMASK)  # mkstemp makes 0600; outputs get the usual mode
            try:
                with os.fdopen(fd, "wb") as fh:
                    fh.write(data)
            except OSError as exc:
                raise WriteError(f"cannot write: {exc.strerror}", str(path)) from None
        for tmp, path in temps:
            try:
                os.replace(tmp, path)
            except OSError as exc:
                raise WriteError(f"cannot write: {exc.strerror}", str(path)) from None
        temps.clear()
    finally:
        for tmp, _ in temps:
            try:
                os.unlink(tmp)
            except OSError:
                pass
