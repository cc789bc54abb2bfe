"""Tetrahedral meshes: the TetMesh container, generators for shapes, and file I/O."""
from .tetmesh import MeshError, TetMesh

__all__ = ["MeshError", "TetMesh"]
