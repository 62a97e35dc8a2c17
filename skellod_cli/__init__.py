"""skellod: skeleton LOD for skinned glTF characters (the implementation; the API is `skellod`)."""

__version__ = "0.1.0"
