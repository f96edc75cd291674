"""Mesh of bodies: nodes, 4-node quads, body ids, and cohesive interface elements (CIEs).

A :class:`Mesh` is plain data (struct of arrays). An *unbreakable* mesh shares nodes between the
elements of one body; :func:`insert_cohesive_elements` turns it into the *breakable* twin in which
every element has its own nodes and a zero-thickness 4-node CIE sits on every internal edge of
every body. The geometry is unchanged by the insertion (same coordinates, same element shapes).

CIE corner order is ``(a0, a1, b1, b0)``: ``a0 -> a1`` is the edge of element A traversed
counter-clockwise in A, ``b0``/``b1`` are the twins of ``a0``/``a1`` in element B.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["Mesh", "make_mesh", "combine_meshes", "insert_cohesive_elements", "element_edges"]


@dataclass
class Mesh:
    """Nodes, quads and (optionally) cohesive interface elements of a set of bodies.

    Attributes
    ----------
    reference_position : ndarray, shape (n_nodes, 2)
        Node coordinates in the stress-free reference configuration (m).
    element_nodes : ndarray of int64, shape (n_elements, 4)
        Corner nodes of each quad, counter-clockwise.
    element_body : ndarray of int64, shape (n_elements,)
        Body (particle) id of each element, ``0 .. n_bodies-1``.
    cie_nodes : ndarray of int64, shape (n_cie, 4)
        CIE corners ``(a0, a1, b1, b0)``; empty for an unbreakable mesh. CIEs made by
        :func:`insert_cohesive_elements` are numbered in the order of face A's edge id.
    cie_elements : ndarray of int64, shape (n_cie, 2)
        Elements A and B on either side of each CIE (A the lower-numbered one when made by
        :func:`insert_cohesive_elements`).
    cie_edges : ndarray of int64, shape (n_cie, 2)
        Edge ids (``4 * element + local edge``) of faces A and B of each CIE.
    node_origin : ndarray of int64, shape (n_nodes,)
        For each node, the node of the unbreakable mesh it was copied from (identity when no
        CIEs were inserted). Twins share an origin; contact never acts between a node and a
        segment that ends at one of its twins.
    """

    reference_position: np.ndarray
    element_nodes: np.ndarray
    element_body: np.ndarray
    cie_nodes: np.ndarray = field(default_factory=lambda: np.zeros((0, 4), np.int64))
    cie_elements: np.ndarray = field(default_factory=lambda: np.zeros((0, 2), np.int64))
    cie_edges: np.ndarray = field(default_factory=lambda: np.zeros((0, 2), np.int64))
    node_origin: np.ndarray | None = None

    def __post_init__(self):
        if self.node_origin is None:
            self.node_origin = np.arange(len(self.reference_position), dtype=np.int64)

    @property
    def n_nodes(self) -> int:
        return int(self.reference_position.shape[0])

    @property
    def n_elements(self) -> int:
        return int(self.element_nodes.shape[0])

    @property
    def n_cie(self) -> int:
        return int(self.cie_nodes.shape[0])

    @property
    def n_bodies(self) -> int:
        return int(self.element_body.max()) + 1 if self.n_elements else 0

    @property
    def cie_body(self) -> np.ndarray:
        """Body id of each CIE, shape (n_cie,)."""
        return self.element_body[self.cie_elements[:, 0]]

    @property
    def is_breakable(self) -> bool:
        return self.n_cie > 0

    def node_body(self) -> np.ndarray:
        """Body id of each node, shape (n_nodes,) (-1 for a node no element uses)."""
        body = np.full(self.n_nodes, -1, dtype=np.int64)
        body[self.element_nodes.ravel()] = np.repeat(self.element_body, 4)
        return body


def make_mesh(reference_position, element_nodes, element_body=None) -> Mesh:
    """Build a validated :class:`Mesh` of bodies from arrays.

    Parameters
    ----------
    reference_position : array_like, shape (n_nodes, 2)
        Node coordinates (m).
    element_nodes : array_like of int, shape (n_elements, 4)
        Quad corners, counter-clockwise.
    element_body : array_like of int, shape (n_elements,), optional
        Body id per element (default: all elements in body 0). Ids must be 0..n_bodies-1.

    Raises
    ------
    ValueError
        For wrong shapes, out-of-range node indices, non-finite coordinates, bad body ids or an
        element with a non-positive Jacobian (the message names the element).
    """
    from .bulk import bulk_geometry  # positive-Jacobian check lives with the element

    position = np.ascontiguousarray(reference_position, dtype=np.float64)
    if position.ndim != 2 or position.shape[1] != 2:
        raise ValueError(f"reference_position must have shape (n_nodes, 2), got {position.shape}")
    if not np.all(np.isfinite(position)):
        raise ValueError("reference_position contains NaN or infinite coordinates")
    quads = np.ascontiguousarray(element_nodes, dtype=np.int64)
    if quads.ndim != 2 or quads.shape[1] != 4:
        raise ValueError(f"element_nodes must have shape (n_elements, 4), got {quads.shape}")
    if quads.size and (quads.min() < 0 or quads.max() >= len(position)):
        raise ValueError("element_nodes refers to a node index outside 0..n_nodes-1")
    if element_body is None:
        body = np.zeros(len(quads), dtype=np.int64)
    else:
        body = np.ascontiguousarray(element_body, dtype=np.int64)
        if body.shape != (len(quads),):
            raise ValueError(
                f"element_body must have shape ({len(quads)},), got {body.shape}")
        if body.size and (body.min() < 0 or len(np.unique(body)) != body.max() + 1):
            raise ValueError("element_body ids must be 0..n_bodies-1 with none missing")
    bulk_geometry(position, quads)
    return Mesh(position, quads, body)


def combine_meshes(parts) -> Mesh:
    """Combine per-body meshes into one mesh, one body per part.

    Parameters
    ----------
    parts : iterable of (nodes (k, 2), quads (j, 4))
        One entry per body, node indices local to the part.
    """
    nodes, quads, bodies = [], [], []
    offset = 0
    for body_id, (part_nodes, part_quads) in enumerate(parts):
        part_nodes = np.asarray(part_nodes, dtype=np.float64)
        nodes.append(part_nodes)
        quads.append(np.asarray(part_quads, dtype=np.int64) + offset)
        bodies.append(np.full(len(part_quads), body_id, dtype=np.int64))
        offset += len(part_nodes)
    if not nodes:
        raise ValueError("parts is empty: a mesh needs at least one body")
    return make_mesh(np.vstack(nodes), np.vstack(quads), np.concatenate(bodies))


def element_edges(element_nodes: np.ndarray) -> np.ndarray:
    """Edges of every element in counter-clockwise order.

    Returns
    -------
    ndarray of int64, shape (4 * n_elements, 2)
        Edge ``4 * e + k`` runs from corner ``k`` to corner ``k + 1`` of element ``e``.
    """
    quads = np.asarray(element_nodes, dtype=np.int64)
    return np.stack([quads, np.roll(quads, -1, axis=1)], axis=2).reshape(-1, 2)


def insert_cohesive_elements(mesh: Mesh) -> Mesh:
    """The breakable twin of ``mesh``: own nodes per element, a CIE on every internal edge.

    An internal edge is one shared by two elements of the same body. Edges between different
    bodies (which share no nodes) are not internal. Node coordinates are copied exactly, so the
    two meshes are geometrically identical.

    Raises
    ------
    ValueError
        If ``mesh`` already has CIEs, or an edge is shared by more than two elements
        (a non-manifold mesh).
    """
    if mesh.is_breakable:
        raise ValueError("mesh already has cohesive elements")
    n_elements = mesh.n_elements
    # Every element corner becomes its own node, numbered 4 * e + k.
    new_nodes = np.arange(4 * n_elements, dtype=np.int64).reshape(n_elements, 4)
    origin = mesh.element_nodes.ravel().copy()
    position = mesh.reference_position[origin].copy()

    edges = element_edges(mesh.element_nodes)
    body_of_edge = np.repeat(mesh.element_body, 4)
    key_lo = np.minimum(edges[:, 0], edges[:, 1])
    key_hi = np.maximum(edges[:, 0], edges[:, 1])
    order = np.lexsort((key_hi, key_lo, body_of_edge))
    sorted_key = np.stack([body_of_edge[order], key_lo[order], key_hi[order]], axis=1)
    same_as_next = np.all(sorted_key[1:] == sorted_key[:-1], axis=1)
    if np.any(same_as_next[1:] & same_as_next[:-1]):
        raise ValueError("an edge is shared by more than two elements (non-manifold mesh)")
    first = np.flatnonzero(same_as_next)
    # The stable sort puts the lower edge id first, so side A is the lower-numbered element.
    edge_a = order[first]
    edge_b = order[first + 1]
    # CIEs numbered in the order of side A's edge (element, then corner), which is the node
    # order: the CIE kernel then reads the nodes, and the per-node gather the CIE forces, in
    # a forward sweep the hardware prefetches. In the order of the original node ids, both
    # jumped about inside each body, and a breakable step on 1e5 quads took 1.25x as long.
    by_edge = np.argsort(edge_a, kind="stable")
    edge_a = edge_a[by_edge]
    edge_b = edge_b[by_edge]
    # Edge ids are 4 * e + k, so the new nodes of an edge follow from the id alone.
    elem_a, corner_a = edge_a // 4, edge_a % 4
    elem_b, corner_b = edge_b // 4, edge_b % 4
    a0 = new_nodes[elem_a, corner_a]
    a1 = new_nodes[elem_a, (corner_a + 1) % 4]
    # Element B runs the shared edge the other way: its corner k is the twin of a1.
    b1 = new_nodes[elem_b, corner_b]
    b0 = new_nodes[elem_b, (corner_b + 1) % 4]
    if not (np.all(origin[b0] == origin[a0]) and np.all(origin[b1] == origin[a1])):
        raise ValueError("neighbouring elements run a shared edge the same way: "
                         "element_nodes must all be counter-clockwise")
    cie_nodes = np.stack([a0, a1, b1, b0], axis=1)
    return Mesh(
        reference_position=position,
        element_nodes=new_nodes,
        element_body=mesh.element_body.copy(),
        cie_nodes=cie_nodes,
        cie_elements=np.stack([elem_a, elem_b], axis=1),
        cie_edges=np.stack([edge_a, edge_b], axis=1),
        node_origin=origin,
    )
