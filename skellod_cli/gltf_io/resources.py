"""Resolving buffer and image URIs without ever leaving the asset's folder."""

from __future__ import annotations

import base64
import binascii
import os
import re
from pathlib import Path
from urllib.parse import unquote

from skellod_cli.errors import InputError

# Data URIs beyond this are refused before decoding: a 4 GiB base64 string is an attack, not an asset.
MAX_DATA_URI_BYTES = 512 * 1024 * 1024
MAX_RESOURCE_BYTES = 2 * 1024 * 1024 * 1024

_SCHEME = re.compile(r"^[A-Za-z][A-Za-z0-9+.\-]*:")
_DATA_URI = re.compile(r"^data:([^,;]*)((?:;[^,;]*)*),(.*)$", re.S)


def decode_data_uri(uri: str, where: str, file: str) -> tuple[bytes, str]:
    """Decode a `data:` URI into (bytes, mime type); only base64 payloads are allowed."""
    match = _DATA_URI.match(uri)
    if not match:
        raise InputError(f"{where}: malformed data URI", file)
    mime, params, payload = match.groups()
    if ";base64" not in params:
        raise InputError(f"{where}: data URI is not base64-encoded", file)
    if len(payload) // 4 * 3 > MAX_DATA_URI_BYTES:
        raise InputError(f"{where}: data URI of {len(payload)} characters is larger than "
                         f"{MAX_DATA_URI_BYTES >> 20} MiB", file)
    try:
        return base64.b64decode(payload, validate=True), mime
    except (binascii.Error, ValueError):
        raise InputError(f"{where}: data URI is not valid base64", file) from None


def resolve_uri(uri: str, base_dir: Path, root: Path, where: str, file: str) -> Path:
    """Map a relative URI to a path inside `root`, refusing anything that could escape it.

    Refused without touching the file system beyond `root`: absolute paths, any scheme (`file:`,
    `http:`...), `..` that climbs out (also percent-encoded), and links whose target is outside.
    """
    if not isinstance(uri, str) or not uri:
        raise InputError(f"{where}: uri must be a non-empty string", file)
    if _SCHEME.match(uri):
        scheme = uri.split(":", 1)[0].lower()
        raise InputError(f"{where}: uri scheme '{scheme}:' is refused; only relative paths inside "
                         "the asset folder are read", file)
    decoded = unquote(uri)
    if "\x00" in decoded:
        raise InputError(f"{where}: uri contains a NUL character", file)
    if decoded.startswith(("/", "\\")) or re.match(r"^[A-Za-z]:[\\/]", decoded) or _SCHEME.match(decoded):
        raise InputError(f"{where}: absolute uri '{uri}' is refused; only relative paths inside "
                         "the asset folder are read", file)
    candidate = Path(os.path.normpath(base_dir / decoded))
    real_root = Path(os.path.realpath(root))
    if not _inside(Path(os.path.abspath(candidate)), Path(os.path.abspath(root))):
        raise InputError(f"{where}: uri '{uri}' points outside the asset folder", file,
                         hint="use --resource-root to allow a wider folder")
    real = Path(os.path.realpath(candidate))
    if not _inside(real, real_root):
        raise InputError(f"{where}: uri '{uri}' is a link to a file outside the asset folder", file,
                         hint="use --resource-root to allow a wider folder")
    return real


def read_resource(path: Path, where: str, file: str) -> bytes:
    """Read a resolved resource, refusing non-regular files and absurd sizes."""
    try:
        st = path.stat()
    except OSError:
        raise InputError(f"{where}: '{path.name}' not found", file) from None
    if not path.is_file():
        raise InputError(f"{where}: '{path.name}' is not a regular file", file)
    if st.st_size > MAX_RESOURCE_BYTES:
        raise InputError(f"{where}: '{path.name}' is larger than {MAX_RESOURCE_BYTES >> 30} GiB", file)
    try:
        return path.read_bytes()
    except OSError as exc:
        raise InputError(f"{where}: cannot read '{path.name}': {exc.strerror}", file) from None


def _inside(path: Path, root: Path) -> bool:
    return path == root or root in path.parents
