"""skellod: skeleton LOD for skinned glTF characters."""

__version__ = "0.1.0"
