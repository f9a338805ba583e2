"""Connectivity of tet and triangle meshes: cells (tets or triangles) that share a vertex
belong to one connected component (SPEC section 4, metric 1)."""

from __future__ import annotations

import numpy as np


def cell_components(cells: np.ndarray, n_vertices: int) -> tuple[int, np.ndarray]:
    """Connected components of cells (M, k) (triangles or tets) that share a vertex.

    Returns (count, labels (M,) in 0..count-1). Unreferenced vertices form no
    component. Merge duplicate vertex positions first where that is meant
    (:func:`physcomp.mesh.surface.weld`).
    """
    import scipy.sparse as sp  # heavy: scipy, imported where needed
    # heavy (scipy.sparse): imported where needed
    from scipy.sparse.csgraph import connected_components

    cells = np.asarray(cells, dtype=np.int64)
    if len(cells) == 0:
        return 0, np.zeros(0, dtype=np.int64)
    # Linking consecutive corners of each cell connects all its vertices.
    rows = cells[:, :-1].ravel()
    cols = cells[:, 1:].ravel()
    graph = sp.coo_matrix((np.ones(len(rows), dtype=np.int8), (rows, cols)),
                          shape=(n_vertices, n_vertices))
    _, vertex_label = connected_components(graph, directed=False)
    count_labels, labels = np.unique(vertex_label[cells[:, 0]], return_inverse=True)
    return len(count_labels), labels.ravel()
