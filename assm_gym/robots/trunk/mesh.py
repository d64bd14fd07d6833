"""A procedural, layered tetrahedral mesh of the notched, tapered trunk.

Geometry (docs/robots.md, "The soft trunk"), in mm, with ``s`` the distance below the base:
a cone of length 195 mm whose radius tapers linearly from 13 mm (base, s = 0) to
5 mm (tip), cut by 10 V-notches centred at ``s_k = 24 + 17.5 k`` (k = 0..9). The
neck radius is 2.5 mm for k = 0..3 and 2.0 mm for k = 4..9; every notch spans
+-3.45 mm about its centre at the outer surface (20.55 .. 27.45 mm for the first),
so its flanks are steep near the base, where the cone is thick, and flatter toward
the tip. World frame: z up, base at z = 0, the trunk hangs along -z (z = -s).

The mesh is a stack of *layers*: every layer is the same disk template (a centre
node and ``n_rings`` concentric rings of 6, 12, 18 ... nodes) scaled to the local
radius r(s) of the notched profile. Neighbouring layers are joined by prisms, each
split into three tetrahedra with a diagonal rule that depends only on the template
indices (from the higher-index bottom vertex to the lower-index top vertex), so
shared faces conform and every edge joins nodes at most one layer of nodes apart:
with nodes numbered layer by layer, the half-bandwidth of the stiffness matrix is
``3 * nodes_per_layer + 2`` DOFs (with the prism-averaged volumetric term, which
couples the six nodes of a prism, plus 3 times the template's triangle span).
Layers sit on every kink of the profile (the flank
ends and the neck of each notch), so the V-notches are represented exactly by the
piecewise-linear radius between layers. The outer polygon of the template is scaled
to the area of the circle it replaces.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import reverse_cuthill_mckee

LENGTH = 195.0          # trunk length [mm]
R_BASE = 13.0           # radius at the base [mm]
R_TIP = 5.0             # radius at the tip [mm]
N_NOTCH = 10
NOTCH_FIRST = 24.0      # centre of notch 0 below the base [mm]
NOTCH_PITCH = 17.5      # distance between notch centres [mm]
NOTCH_HALF_WIDTH = 3.45  # half-width of a notch at the outer surface [mm]
FIXED_LENGTH = 20.0     # nodes within this distance of the base are clamped [mm]


def notch_centres() -> np.ndarray:
    """Centres s_k of the 10 notches, distance below the base [mm]."""
    return NOTCH_FIRST + NOTCH_PITCH * np.arange(N_NOTCH)


def neck_radii() -> np.ndarray:
    """Neck radius of each notch [mm] (2.5 for k = 0..3, 2.0 for k = 4..9)."""
    return np.where(np.arange(N_NOTCH) < 4, 2.5, 2.0)


def cone_radius(s, length=LENGTH, r_base=R_BASE, r_tip=R_TIP):
    """Radius of the un-notched cone at distance ``s`` below the base [mm]."""
    return r_base + (r_tip - r_base) * np.asarray(s, float) / length


def profile_radius(s, notched: bool = True, length=LENGTH, r_base=R_BASE, r_tip=R_TIP):
    """Outer radius r(s) of the (notched) trunk at distance ``s`` below the base [mm].

    Inside notch k (|s - s_k| < w) the radius falls linearly from the cone radius
    at the flank ends s_k +- w to the neck radius at s_k (a V).
    """
    s = np.asarray(s, float)
    r = cone_radius(s, length, r_base, r_tip)
    if not notched:
        return r
    w = NOTCH_HALF_WIDTH
    for c, rn in zip(notch_centres(), neck_radii()):
        d = np.abs(s - c)
        inside = d < w
        edge = cone_radius(np.where(s < c, c - w, c + w), length, r_base, r_tip)
        v = rn + (edge - rn) * d / w
        r = np.where(inside, np.minimum(r, v), r)
    return r


def ring_sizes(n_rings) -> tuple[int, ...]:
    """Nodes per ring of the template: an int k means rings of 6, 12, .., 6k;
    a tuple gives the sizes directly, e.g. (12,) for a centre and one ring of 12."""
    if isinstance(n_rings, (int, np.integer)):
        if n_rings < 1:
            raise ValueError("n_rings >= 1")
        return tuple(6 * j for j in range(1, n_rings + 1))
    sizes = tuple(int(k) for k in n_rings)
    if not sizes or min(sizes) < 3:
        raise ValueError("ring sizes must be >= 3")
    return sizes


def disk_template(n_rings=2):
    """The cross-section template: unit-disk nodes and their triangles.

    Node 0 is the centre; ring j has ``sizes[j]`` nodes (:func:`ring_sizes`) at
    radius ``(j + 1) / len(sizes) * a`` with angles ``2 pi k / sizes[j]``, where
    ``a`` scales the outer polygon to the area of the unit circle. Returns
    ``(pts (m, 2), tris (t, 3), ring (m,))``: ``ring[i]`` is the ring of node i
    (0 for the centre, 1 for the innermost ring). Triangles are counter-clockwise.
    The nodes are numbered by reverse Cuthill-McKee on the triangle graph, which
    keeps the index span of every triangle small (5 for n_rings = 2), hence the
    band of the prism-coupled (B-bar) stiffness narrow.
    """
    sizes = ring_sizes(n_rings)
    nr = len(sizes)
    n_out = sizes[-1]
    a = np.sqrt(np.pi / (0.5 * n_out * np.sin(2 * np.pi / n_out)))
    pts, ring, starts = [np.zeros(2)], [0], []
    for j, nj in enumerate(sizes):
        starts.append(len(pts))
        for t in 2 * np.pi * np.arange(nj) / nj:
            pts.append(a * (j + 1) / nr * np.array([np.cos(t), np.sin(t)]))
            ring.append(j + 1)
    n0 = sizes[0]
    tris = [(0, 1 + k, 1 + (k + 1) % n0) for k in range(n0)]      # centre fan
    for j in range(nr - 1):                  # band between ring j and ring j + 1
        n1, n2 = sizes[j], sizes[j + 1]
        s1, s2 = starts[j], starts[j + 1]
        i1 = i2 = 0
        while i1 < n1 or i2 < n2:
            # advance on the ring whose next node comes first in angle
            t1 = (i1 + 1) / n1 if i1 < n1 else np.inf
            t2 = (i2 + 1) / n2 if i2 < n2 else np.inf
            if t2 <= t1:
                tris.append((s1 + i1 % n1, s2 + i2 % n2, s2 + (i2 + 1) % n2))
                i2 += 1
            else:
                tris.append((s1 + i1 % n1, s2 + i2 % n2, s1 + (i1 + 1) % n1))
                i1 += 1
    pts, tris, ring = np.array(pts), np.array(tris, dtype=np.int64), np.array(ring)
    n = len(pts)
    e = np.concatenate([tris[:, [0, 1]], tris[:, [1, 2]], tris[:, [0, 2]]])
    G = csr_matrix((np.ones(2 * len(e)), (np.r_[e[:, 0], e[:, 1]], np.r_[e[:, 1], e[:, 0]])),
                   shape=(n, n))
    order = np.asarray(reverse_cuthill_mckee(G, symmetric_mode=True))
    inv = np.empty(n, dtype=np.int64)
    inv[order] = np.arange(n)
    return pts[order], inv[tris], ring[order]


def layer_positions(ds: float = 11.0, ds_flank: float = 1.15, notched: bool = True,
                    length: float = LENGTH, grading: float = 2.0) -> np.ndarray:
    """Distances below the base of the mesh layers [mm], increasing from 0.

    Breakpoints: the base, the clamped zone's end, and (notched) the two flank ends
    and the neck of every notch, and the tip; an interval between breakpoints is
    cut into ``ceil(len / ds)`` equal slabs (``ds_flank`` for the notch flanks,
    whose layers sit at distances ``w (k / n)^grading`` from the neck, so a grading
    above 1 refines toward the neck, where the bending concentrates).
    The clamped zone ends at the first notch's upper flank (20.55 mm), the first
    layer past ``FIXED_LENGTH``.
    """
    if ds <= 0 or ds_flank <= 0:
        raise ValueError("ds, ds_flank > 0")
    pieces = []   # (start, end, max slab, grading toward: -1 start, +1 end, 0 none)
    if notched:
        w = NOTCH_HALF_WIDTH
        c = notch_centres()
        s_fix = c[0] - w
        pieces.append((0.0, s_fix, 10.5, 0))
        for k in range(N_NOTCH):
            pieces.append((c[k] - w, c[k], ds_flank, 1))
            pieces.append((c[k], c[k] + w, ds_flank, -1))
            end = c[k + 1] - w if k + 1 < N_NOTCH else length
            pieces.append((c[k] + w, end, ds, 0))
    else:
        pieces.append((0.0, FIXED_LENGTH, ds, 0))
        pieces.append((FIXED_LENGTH, length, ds, 0))
    s = [0.0]
    for a, b, h, toward in pieces:
        n = max(1, int(np.ceil((b - a) / h - 1e-9)))
        t = np.arange(1, n + 1) / n
        if toward == -1:           # fine near a
            t = t ** grading
        elif toward == 1:          # fine near b
            t = 1 - (np.arange(n - 1, -1, -1) / n) ** grading
        s.extend(a + (b - a) * t)
    return np.array(s)


@dataclass
class TrunkMesh:
    """A layered tetrahedral mesh.

    Attributes:
        nodes: rest positions (N, 3) [mm], world frame (z up, z = -s).
        tets: (E, 4) node indices, positively oriented.
        layer_s: (n_layers,) distance below the base of each layer [mm].
        nodes_per_layer: m; node ``l * m + i`` is template node i of layer l.
        fixed: (N,) bool, the clamped nodes (a prefix of the node list).
        template: ``(pts, tris, ring)`` of :func:`disk_template`.
        prisms: (P, 6) nodes (bottom a, b, c, top a, b, c) of the prism whose three
            tets are ``tets[3 p: 3 p + 3]``.
    """
    nodes: np.ndarray
    tets: np.ndarray
    layer_s: np.ndarray
    nodes_per_layer: int
    fixed: np.ndarray
    template: tuple = field(repr=False)
    prisms: np.ndarray = field(default=None, repr=False)

    @property
    def n_nodes(self) -> int:
        return len(self.nodes)

    @property
    def n_fixed(self) -> int:
        return int(self.fixed.sum())

    @property
    def tip_node(self) -> int:
        """The centre node of the last layer (the end effector)."""
        return (len(self.layer_s) - 1) * self.nodes_per_layer + self.centre

    @property
    def centre(self) -> int:
        """Template index of the centre node."""
        return int(np.flatnonzero(self.template[2] == 0)[0])

    def centreline(self) -> np.ndarray:
        """Node indices of the layer centres, base to tip."""
        return np.arange(len(self.layer_s)) * self.nodes_per_layer + self.centre

    def layer_nodes(self, layer: int) -> np.ndarray:
        """Node indices of one layer."""
        m = self.nodes_per_layer
        return np.arange(layer * m, (layer + 1) * m)

    def outer_ring(self, layer: int) -> np.ndarray:
        """Node indices of a layer's outer ring, in angular order."""
        pts, _, ring = self.template
        idx = np.flatnonzero(ring == ring.max())
        idx = idx[np.argsort(np.arctan2(pts[idx, 1], pts[idx, 0]))]
        return layer * self.nodes_per_layer + idx

    def half_bandwidth(self, prisms: bool = False) -> int:
        """Largest |I - J| over coupled DOFs I, J (3 DOFs per node, node-major),
        coupling through the tets (or the whole prisms)."""
        t = self.prisms if prisms else self.tets
        d = np.abs(t[:, :, None] - t[:, None, :]).max()
        return int(3 * d + 2)


def build_mesh(ds: float = 11.0, ds_flank: float = 1.15, n_rings=(8,),
               notched: bool = True, length: float = LENGTH, r_base: float = R_BASE,
               r_tip: float = R_TIP, fixed_length: float = FIXED_LENGTH,
               grading: float = 2.0) -> TrunkMesh:
    """Build the layered tet mesh of the trunk.

    The defaults give 73 layers of 9 nodes, a centre and a ring of 8 (657 nodes,
    1728 tets; the reference mesh has 709 and 1972): one slab between notches,
    three per notch flank, graded toward the neck. ``n_rings=2, ds_flank=1.75``
    (1007 nodes, 3744 tets) is finer across the section and about 2x slower.

    Args:
        ds: largest slab thickness between notches [mm].
        ds_flank: largest slab thickness on a notch flank [mm].
        n_rings: the cross-section template (:func:`ring_sizes`; (8,): 9 nodes,
            2: 19 nodes).
        grading: refinement of the flank layers toward the neck (1: uniform).
        notched: False gives the plain cone (or cylinder, r_base = r_tip).
        length, r_base, r_tip: the cone [mm].
        fixed_length: nodes with s <= fixed_length are clamped [mm]; for the notched
            trunk the layer at the first notch's upper flank (20.55 mm) is clamped
            too, being the first layer past 20 mm.
    """
    pts, tris, ring = disk_template(n_rings)
    if notched:
        s = layer_positions(ds, ds_flank, True, length, grading)
    else:
        s = layer_positions(ds, ds_flank, False, length)
    m = len(pts)
    r = profile_radius(s, notched, length, r_base, r_tip)
    nodes = np.empty((len(s) * m, 3))
    for l in range(len(s)):
        nodes[l * m:(l + 1) * m, 0] = r[l] * pts[:, 0]
        nodes[l * m:(l + 1) * m, 1] = r[l] * pts[:, 1]
        nodes[l * m:(l + 1) * m, 2] = -s[l]
    tets, prisms = [], []
    for l in range(len(s) - 1):
        for tri in tris:
            a, b, c = sorted(int(i) for i in tri)
            A, B, C = l * m + a, l * m + b, l * m + c          # bottom = layer l
            A2, B2, C2 = A + m, B + m, C + m                   # top = layer l + 1
            prisms.append((A, B, C, A2, B2, C2))
            # diagonals from the higher-index node of layer l to the lower of l + 1
            tets.append((A, B, C, A2))
            tets.append((A2, B, C, B2))
            tets.append((A2, C, C2, B2))
    tets = np.array(tets, dtype=np.int64)
    vol = signed_volumes(nodes, tets)
    flip = vol < 0
    tets[flip, 2], tets[flip, 3] = tets[flip, 3].copy(), tets[flip, 2].copy()
    s_fix = fixed_length
    if notched:
        s_fix = max(fixed_length, s[s > fixed_length - 1e-9][0])
    fixed = -nodes[:, 2] <= s_fix + 1e-9
    return TrunkMesh(nodes, tets, s, m, fixed, (pts, tris, ring),
                     np.array(prisms, dtype=np.int64))


def signed_volumes(nodes: np.ndarray, tets: np.ndarray) -> np.ndarray:
    """Signed volume of each tet [mm^3] (positive: counter-clockwise base seen from
    the fourth vertex's opposite side, i.e. det[x1-x0, x2-x0, x3-x0] / 6 > 0)."""
    x = nodes[tets]
    return np.linalg.det(np.stack([x[:, 1] - x[:, 0], x[:, 2] - x[:, 0],
                                   x[:, 3] - x[:, 0]], axis=-1)) / 6.0


def tet_quality(nodes: np.ndarray, tets: np.ndarray) -> np.ndarray:
    """Mean-ratio quality of each tet: 1 for the regular tet, 0 when degenerate,
    negative when inverted. q = 12 (3 |V|)^(2/3) / sum(edge^2) * sign(V)."""
    x = nodes[tets]
    v = signed_volumes(nodes, tets)
    pairs = [(0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3)]
    l2 = sum(((x[:, i] - x[:, j]) ** 2).sum(-1) for i, j in pairs)
    return np.sign(v) * 12.0 * (3.0 * np.abs(v)) ** (2.0 / 3.0) / l2
