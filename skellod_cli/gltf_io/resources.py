"""Resolving buffer and image URIs without ever leaving the asset's folder, and reading files
without hanging on a pipe or a device."""

from __future__ import annotations

import base64
import binascii
import os
import re
import stat
from pathlib import Path
from urllib.parse import unquote

from skellod_cli.errors import InputError

# Data URIs beyond this are refused before decoding: a 4 GiB base64 string is an attack, not an asset.
MAX_DATA_URI_BYTES = 512 * 1024 * 1024
MAX_RESOURCE_BYTES = 2 * 1024 * 1024 * 1024
MAX_URI_CHARS = 4096  # PATH_MAX on Linux; a longer relative path cannot name a file

_SCHEME = re.compile(r"^[A-Za-z][A-Za-z0-9+.\-]*:")
_DRIVE = re.compile(r"^[A-Za-z]:([\\/]|$)")
_DATA_URI = re.compile(r"^data:([^,;]*)((?:;[^,;]*)*),(.*)$", re.S | re.I)


def is_data_uri(uri) -> bool:
    """Whether `uri` is a `data:` URI (the scheme is case-insensitive)."""
    return isinstance(uri, str) and uri[:5].lower() == "data:"


def decode_data_uri(uri: str, where: str, file: str) -> tuple[bytes, str]:
    """Decode a `data:` URI into (bytes, mime type); only base64 payloads are allowed."""
    head = uri[:256]
    comma = head.find(",")
    if comma < 0:
        raise InputError(f"{where}: malformed data URI", file)
    match = _DATA_URI.match(head[:comma + 1])
    if not match:
        raise InputError(f"{where}: malformed data URI", file)
    mime, params, _ = match.groups()
    if ";base64" not in params.lower():
        raise InputError(f"{where}: data URI is not base64-encoded", file)
    payload_chars = len(uri) - comma - 1
    # Checked before decoding: the size follows from the length of the text alone.
    if payload_chars // 4 * 3 > MAX_DATA_URI_BYTES:
        raise InputError(f"{where}: data URI of {payload_chars} characters is larger than "
                         f"{MAX_DATA_URI_BYTES >> 20} MiB", file)
    try:
        return base64.b64decode(uri[comma + 1:], validate=True), mime
    except (binascii.Error, ValueError):
        raise InputError(f"{where}: data URI is not valid base64", file) from None


def resolve_uri(uri: str, base_dir: Path, root: Path, where: str, file: str) -> Path:
    """Map a relative URI to a path inside `root`, refusing anything that could escape it.

    Refused without touching the file system beyond `root`: absolute paths, any scheme (`file:`,
    `http:`...), `..` that climbs out (also percent-encoded or with backslashes), and links
    whose target is outside. The file itself is not opened; it need not exist.
    """
    if not isinstance(uri, str) or not uri:
        raise InputError(f"{where}: uri must be a non-empty string", file)
    shown = uri if len(uri) <= 80 else uri[:77] + "..."
    if len(uri) > MAX_URI_CHARS:
        raise InputError(f"{where}: uri of {len(uri)} characters is longer than any path", file)
    for text in (uri, unquote(uri)):
        if _DRIVE.match(text) or text.startswith(("/", "\\")):
            raise InputError(f"{where}: absolute uri '{shown}' is refused; only relative paths "
                             "inside the asset folder are read", file)
        if _SCHEME.match(text):
            scheme = text.split(":", 1)[0].lower()
            raise InputError(f"{where}: uri scheme '{scheme}:' is refused; only relative paths "
                             "inside the asset folder are read", file)
    # Windows exporters write backslashes; as separators they also cannot smuggle in a '..'.
    decoded = unquote(uri).replace("\\", "/")
    if "\x00" in decoded:
        raise InputError(f"{where}: uri contains a NUL character", file)
    candidate = Path(os.path.normpath(Path(base_dir) / decoded))
    if not _inside(Path(os.path.abspath(candidate)), Path(os.path.abspath(root))):
        raise InputError(f"{where}: uri '{shown}' points outside the asset folder", file,
                         hint="use --resource-root to allow a wider folder")
    # realpath follows links without opening the target, so nothing outside is ever read.
    real = Path(os.path.realpath(candidate))
    if not _inside(real, Path(os.path.realpath(root))):
        raise InputError(f"{where}: uri '{shown}' is a link to a file outside the asset folder",
                         file, hint="use --resource-root to allow a wider folder")
    return real


def read_resource(path: Path, where: str, file: str) -> bytes:
    """Read a resolved resource, refusing non-regular files and absurd sizes."""
    try:
        return read_file(path, MAX_RESOURCE_BYTES, file, what=f"{where}: '{path.name}'",
                         follow_links=False)
    except InputError as exc:
        raise InputError(exc.message, file, exc.hint) from None


def read_file(path: Path, limit: int, file: str, what: str | None = None,
              follow_links: bool = True) -> bytes:
    """All bytes of a regular file of at most `limit` bytes; InputError naming `file` otherwise.

    The file is opened without blocking and checked with fstat before reading, so a named pipe,
    a device or a folder fails at once instead of hanging or reading forever. With
    `follow_links` False the last component must not be a link (it was resolved already).
    """
    prefix = f"{what} " if what else ""
    flags = os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_CLOEXEC", 0)
    if not follow_links:
        flags |= getattr(os, "O_NOFOLLOW", 0)
    try:
        fd = os.open(path, flags)
    except FileNotFoundError:
        raise InputError(f"{prefix}not found" if what else "file not found", file) from None
    except IsADirectoryError:
        raise InputError(f"{prefix}is a folder, not a file" if what else
                         "is a folder, not a glTF file", file) from None
    except OSError as exc:
        raise InputError(f"{prefix}cannot be read: {exc.strerror}", file) from None
    try:
        st = os.fstat(fd)
        if stat.S_ISDIR(st.st_mode):
            raise InputError(f"{prefix}is a folder, not a file" if what else
                             "is a folder, not a glTF file", file)
        if not stat.S_ISREG(st.st_mode):
            raise InputError(f"{prefix}is not a regular file (a pipe or a device)", file)
        if st.st_size > limit:
            raise InputError(f"{prefix}is {st.st_size >> 20} MiB, larger than the "
                             f"{limit >> 20} MiB limit", file)
        chunks, total = [], 0
        while True:
            # ask for what fstat promised (+1 to see the end): os.read allocates what it is asked
            chunk = os.read(fd, min(limit + 1 - total, max(st.st_size + 1 - total, 1 << 16)))
            if not chunk:
                break
            chunks.append(chunk)
            total += len(chunk)
            if total > limit:  # the file grew while being read
                raise InputError(f"{prefix}is larger than the {limit >> 20} MiB limit", file)
        return b"".join(chunks)
    except OSError as exc:
        raise InputError(f"{prefix}cannot be read: {exc.strerror}", file) from None
    finally:
        os.close(fd)


def _inside(path: Path, root: Path) -> bool:
    return path == root or root in path.parents
