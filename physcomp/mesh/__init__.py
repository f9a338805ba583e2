"""Meshes: the TetMesh, file I/O, surface repair, tetrahedralization and quality."""
