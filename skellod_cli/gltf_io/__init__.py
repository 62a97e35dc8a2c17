"""The only package that touches glTF bytes: reading, accessor decoding, writing."""

from skellod_cli.gltf_io.reader import Document, read

__all__ = ["Document", "read"]
