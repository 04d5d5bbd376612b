"""Box geometry of the scene graph: PCA-oriented boxes, node/edge descriptors, gaps, IoU.

Every box here stores HALF extents ``h`` (centre ± h along each axis). Open3D's
``OrientedBoundingBox.extent`` is the FULL side length (= 2·h); the reference code treats Open3D's
extent as a half length and so doubles every size (ALGORITHMS.md §5). Nothing in this package does.

Symbols: M boxes, E directed edges, P points.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

logger = logging.getLogger(__name__)

NODE_DIM = 19
"""Length of :func:`node_descriptor` rows."""
EDGE_DIM = 19
"""Length of :func:`edge_descriptor` rows."""
MIN_HALF_EXTENT = 1e-3
"""Half extents are floored at this (metres) so that logs and ratios stay finite for flat boxes."""

NODE_FIELDS = (
    "cx", "cy", "cz", "hx", "hy", "hz", "log_hx", "log_hy", "log_hz",
    "h0_h1", "h1_h2", "h0_h2", "volume", "r00", "r10", "r20", "r01", "r11", "r21",
)
"""Names of the 19 node-descriptor dimensions (``rKC`` = component K of box axis C)."""
EDGE_FIELDS = (
    "dx", "dy", "dz", "dist", "ux", "uy", "uz", "axis0_dot", "axis1_dot", "axis2_dot",
    "h0_ratio", "h1_ratio", "h2_ratio", "log_vol_ratio", "gap", "d_z", "overlap0", "overlap1", "overlap2",
)
"""Names of the 19 edge-descriptor dimensions."""


@dataclass(frozen=True, eq=False)
class OBB:
    """An oriented box.

    Attributes:
        center: (3,) float64 box centre.
        R: (3, 3) float64 rotation whose COLUMNS are the box axes (right-handed, det = +1).
        half_extents: (3,) float64 HALF side lengths along the columns of ``R``
            (Open3D's ``extent`` is twice this).
    """

    center: np.ndarray
    R: np.ndarray
    half_extents: np.ndarray

    def __post_init__(self) -> None:
        if np.shape(self.center) != (3,) or np.shape(self.R) != (3, 3) or np.shape(self.half_extents) != (3,):
            raise ValueError("OBB needs center (3,), R (3, 3) and half_extents (3,)")

    @property
    def volume(self) -> float:
        """Box volume 8·h0·h1·h2."""
        return float(8.0 * np.prod(self.half_extents))

    def corners(self) -> np.ndarray:
        """(8, 3) corner points."""
        signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], np.float64)
        return self.center + (signs * self.half_extents) @ self.R.T

    def contains(self, points: np.ndarray) -> np.ndarray:
        """(P,) bool: which of the (P, 3) ``points`` lie inside the (closed) box."""
        local = (np.asarray(points, np.float64) - self.center) @ self.R
        return np.all(np.abs(local) <= self.half_extents + 1e-12, axis=1)

    @staticmethod
    def axis_aligned(center, half_extents) -> "OBB":
        """An axis-aligned box."""
        return OBB(np.asarray(center, np.float64), np.eye(3), np.asarray(half_extents, np.float64))


def statistical_outlier_mask(points: np.ndarray, k: int = 20, std_ratio: float = 2.0) -> np.ndarray:
    """Statistical outlier removal (the rule of Open3D's ``remove_statistical_outlier``).

    For each point, the mean distance to its ``k`` nearest OTHER points; a point is kept when that
    mean is <= μ + std_ratio·σ over all points (σ the unbiased standard deviation). With fewer than
    ``k + 1`` points everything is kept.

    Args:
        points: (P, 3) float array.
        k: neighbours per point.
        std_ratio: threshold in standard deviations.

    Returns:
        (P,) bool keep mask.
    """
    pts = np.asarray(points, np.float64)
    n = len(pts)
    if n <= k or k <= 0:
        return np.ones(n, bool)
    from scipy.spatial import cKDTree

    dist, _ = cKDTree(pts).query(pts, k=k + 1)
    mean_d = dist[:, 1:].mean(axis=1)
    mu, sigma = mean_d.mean(), mean_d.std(ddof=1)
    return mean_d <= mu + std_ratio * sigma


def _orient(axes: np.ndarray) -> np.ndarray:
    """Deterministic signs: columns 0 and 1 get a positive largest-magnitude component; column 2
    is their cross product (right-handed)."""
    a = axes.copy()
    for c in (0, 1):
        i = int(np.argmax(np.abs(a[:, c])))
        if a[i, c] < 0:
            a[:, c] = -a[:, c]
    a[:, 2] = np.cross(a[:, 0], a[:, 1])
    return a


def _refine_in_plane(x: np.ndarray, axes: np.ndarray) -> np.ndarray:
    """Rotate the two largest PCA axes about the third to the minimum-area rectangle of the
    projected points (rotating calipers over the 2D convex hull's edge directions); in-plane axes
    ordered by decreasing extent. Fixes PCA's arbitrary in-plane axes for square footprints."""
    uv = x @ axes[:, :2]
    try:
        from scipy.spatial import ConvexHull, QhullError

        hull = uv[ConvexHull(uv).vertices]
    except (QhullError, ValueError):
        return axes
    edges = np.roll(hull, -1, axis=0) - hull
    ang = np.unique(np.mod(np.arctan2(edges[:, 1], edges[:, 0]), np.pi / 2))
    c, s = np.cos(ang), np.sin(ang)
    u = hull @ np.stack([c, s])  # (H, A) coordinates along each candidate direction
    v = hull @ np.stack([-s, c])
    area = (u.max(0) - u.min(0)) * (v.max(0) - v.min(0))
    pca_area = np.ptp(uv[:, 0]) * np.ptp(uv[:, 1])
    k = int(np.argmin(area))
    if area[k] >= pca_area * (1 - 1e-9):
        return axes
    a0 = axes[:, 0] * c[k] + axes[:, 1] * s[k]
    a1 = -axes[:, 0] * s[k] + axes[:, 1] * c[k]
    if (v[:, k].max() - v[:, k].min()) > (u[:, k].max() - u[:, k].min()):
        a0, a1 = a1, a0
    return np.stack([a0, a1, axes[:, 2]], axis=1)


def fit_obb(points: np.ndarray, sor_neighbors: int = 20, sor_std: float = 2.0, max_points: int = 20000, refine: bool = True) -> OBB:
    """PCA-oriented bounding box of a point set, after statistical outlier removal.

    Points are centred, outliers removed (:func:`statistical_outlier_mask`), the axes are the
    eigenvectors of the covariance in decreasing eigenvalue order, and the box is the tight min/max
    extent along those axes. Ours (``refine=True``): the two largest axes are then rotated about the
    third to the minimum-area rectangle of the projected points (pure PCA — Open3D's and the
    reference's — tilts boxes of square footprints by 45°, inflating them by √2); signs are fixed by
    :func:`_orient`. Sets larger than ``max_points`` are
    subsampled deterministically (every k-th point) first.

    Args:
        points: (P, 3) points, P >= 1.
        sor_neighbors: SOR neighbours (0 disables SOR).
        sor_std: SOR standard-deviation ratio.
        max_points: subsampling cap.
        refine: minimum-area in-plane refinement of the PCA axes.

    Returns:
        The box; half extents floored at :data:`MIN_HALF_EXTENT`.
    """
    pts = np.asarray(points, np.float64).reshape(-1, 3)
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    if len(pts) == 0:
        raise ValueError("fit_obb needs at least one finite point")
    if len(pts) > max_points:
        pts = pts[:: int(np.ceil(len(pts) / max_points))]
    if sor_neighbors > 0:
        keep = statistical_outlier_mask(pts, sor_neighbors, sor_std)
        if keep.sum() >= 1:
            pts = pts[keep]
    mean = pts.mean(axis=0)
    x = pts - mean
    if len(pts) >= 2:
        w, v = np.linalg.eigh(x.T @ x / len(pts))
        axes = v[:, np.argsort(w)[::-1]]
        if refine:
            axes = _refine_in_plane(x, axes)
        axes = _orient(axes)
    else:
        axes = np.eye(3)
    local = x @ axes
    lo, hi = local.min(axis=0), local.max(axis=0)
    center = mean + axes @ ((lo + hi) / 2.0)
    half = np.maximum((hi - lo) / 2.0, MIN_HALF_EXTENT)
    return OBB(center, axes, half)


def stack_obbs(obbs) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(M, 3) centres, (M, 3, 3) rotations, (M, 3) half extents of a sequence of boxes."""
    obbs = list(obbs)
    if not obbs:
        return np.zeros((0, 3)), np.zeros((0, 3, 3)), np.zeros((0, 3))
    c = np.stack([o.center for o in obbs]).astype(np.float64)
    R = np.stack([o.R for o in obbs]).astype(np.float64)
    h = np.maximum(np.stack([o.half_extents for o in obbs]).astype(np.float64), MIN_HALF_EXTENT)
    return c, R, h


def node_descriptor(obbs) -> np.ndarray:
    """The 19-d geometric node descriptor (ALGORITHMS.md §5).

    Dimensions: 0–2 centre c; 3–5 half extents h (HALF lengths); 6–8 log h; 9 h0/h1; 10 h1/h2;
    11 h0/h2; 12 volume 8·h0·h1·h2; 13–15 box axis 0 (column 0 of R); 16–18 box axis 1 (column 1).

    Args:
        obbs: M boxes.

    Returns:
        (M, 19) float32.
    """
    c, R, h = stack_obbs(obbs)
    out = np.concatenate(
        [
            c,
            h,
            np.log(h),
            (h[:, 0] / h[:, 1])[:, None],
            (h[:, 1] / h[:, 2])[:, None],
            (h[:, 0] / h[:, 2])[:, None],
            (8.0 * np.prod(h, axis=1))[:, None],
            R[:, :, 0],
            R[:, :, 1],
        ],
        axis=1,
    )
    return out.astype(np.float32).reshape(-1, NODE_DIM)


def _gap_vectors(ci, Ri, hi, cj, Rj, hj) -> np.ndarray:
    """Per-axis separation of box j from box i in box i's frame: (E, 3) max(|Riᵀd| − (hi + |RiᵀRj| hj), 0)."""
    d = cj - ci
    local = np.einsum("eab,ea->eb", Ri, d)  # Riᵀ d
    proj = np.abs(np.einsum("eab,eac->ebc", Ri, Rj))  # |Riᵀ Rj|
    reach = hi + np.einsum("ebc,ec->eb", proj, hj)
    return np.maximum(np.abs(local) - reach, 0.0)


def edge_descriptor(obbs, src: np.ndarray, dst: np.ndarray) -> np.ndarray:
    """The 19-d geometric edge descriptor of directed edges i = src → j = dst (ALGORITHMS.md §5).

    With d = c_j − c_i: 0–2 d; 3 ‖d‖; 4–6 d/‖d‖ (zero when d = 0); 7–9 R_i[:,k]·R_j[:,k] for
    k = 0..2; 10–12 h_j/h_i per axis; 13 log vol_j − log vol_i; 14 OBB gap g = ‖δ‖ with the
    per-axis gap δ = max(|R_iᵀd| − (h_i + |R_iᵀR_j| h_j), 0) (in box i's frame); 15 d_z (= d[2]);
    16–18 per-axis overlap clamp(1 − δ_k/(h_i,k + h_j,k), 0, 1).

    Args:
        obbs: M boxes.
        src: (E,) source indices.
        dst: (E,) target indices.

    Returns:
        (E, 19) float32.
    """
    c, R, h = stack_obbs(obbs)
    src = np.asarray(src, np.int64).reshape(-1)
    dst = np.asarray(dst, np.int64).reshape(-1)
    if len(src) == 0:
        return np.zeros((0, EDGE_DIM), np.float32)
    ci, cj, Ri, Rj, hi, hj = c[src], c[dst], R[src], R[dst], h[src], h[dst]
    d = cj - ci
    n = np.linalg.norm(d, axis=1, keepdims=True)
    u = np.where(n > 1e-12, d / np.maximum(n, 1e-12), 0.0)
    dots = np.einsum("eak,eak->ek", Ri, Rj)
    delta = _gap_vectors(ci, Ri, hi, cj, Rj, hj)
    gap = np.linalg.norm(delta, axis=1, keepdims=True)
    logvol = np.log(np.prod(hj, axis=1)) - np.log(np.prod(hi, axis=1))
    overlap = np.clip(1.0 - delta / (hi + hj), 0.0, 1.0)
    out = np.concatenate([d, n, u, dots, hj / hi, logvol[:, None], gap, d[:, 2:3], overlap], axis=1)
    return out.astype(np.float32)


def pairwise_gap(obbs, src: np.ndarray, dst: np.ndarray) -> np.ndarray:
    """Symmetric OBB gap of box pairs: max of the separation norms measured in either box's frame.

    Each one-sided norm ‖δ‖ is a lower bound on the true minimum distance between the two boxes
    (points of the boxes differ by at least δ_k along each of i's orthogonal axes), so the maximum
    of both is too; for boxes with the same axes it equals the true distance. 0 when they overlap.

    Returns:
        (E,) float64.
    """
    c, R, h = stack_obbs(obbs)
    src = np.asarray(src, np.int64).reshape(-1)
    dst = np.asarray(dst, np.int64).reshape(-1)
    a = np.linalg.norm(_gap_vectors(c[src], R[src], h[src], c[dst], R[dst], h[dst]), axis=1)
    b = np.linalg.norm(_gap_vectors(c[dst], R[dst], h[dst], c[src], R[src], h[src]), axis=1)
    return np.maximum(a, b)


def obb_gap(a: OBB, b: OBB) -> float:
    """Symmetric OBB gap of two boxes (see :func:`pairwise_gap`); 0 when they touch or overlap."""
    return float(pairwise_gap([a, b], np.array([0]), np.array([1]))[0])


def candidate_edges(obbs, max_gap: float = 5.0, chunk: int = 200_000) -> np.ndarray:
    """All ordered pairs (i, j), i ≠ j, whose symmetric OBB gap is < ``max_gap``, in both directions.

    Returns:
        (2, E) int64, sorted by (src, dst).
    """
    obbs = list(obbs)
    m = len(obbs)
    if m < 2:
        return np.zeros((2, 0), np.int64)
    iu, ju = np.triu_indices(m, k=1)
    keep = np.zeros(len(iu), bool)
    for s in range(0, len(iu), chunk):
        keep[s : s + chunk] = pairwise_gap(obbs, iu[s : s + chunk], ju[s : s + chunk]) < max_gap
    i, j = iu[keep], ju[keep]
    src = np.concatenate([i, j])
    dst = np.concatenate([j, i])
    order = np.lexsort((dst, src))
    return np.stack([src[order], dst[order]]).astype(np.int64)


def _halfspaces(o: OBB) -> np.ndarray:
    """(6, 4) half-spaces [n, -b] with n·x − b <= 0 (scipy's HalfspaceIntersection layout)."""
    rows = []
    for k in range(3):
        ax = o.R[:, k]
        off = float(ax @ o.center)
        rows.append(np.r_[ax, -(off + o.half_extents[k])])
        rows.append(np.r_[-ax, off - o.half_extents[k]])
    return np.array(rows)


def intersection_volume(a: OBB, b: OBB) -> float:
    """Exact volume of the intersection of two boxes (convex polytope from half-space clipping)."""
    ra = float(np.linalg.norm(a.half_extents))
    rb = float(np.linalg.norm(b.half_extents))
    if np.linalg.norm(a.center - b.center) >= ra + rb:
        return 0.0
    hs = np.vstack([_halfspaces(a), _halfspaces(b)])
    from scipy.optimize import linprog
    from scipy.spatial import ConvexHull, HalfspaceIntersection, QhullError

    # Chebyshev centre: max r s.t. n·x + r‖n‖ <= b (rows have unit normals).
    A = np.hstack([hs[:, :3], np.ones((len(hs), 1))])
    res = linprog(c=[0, 0, 0, -1], A_ub=A, b_ub=-hs[:, 3], bounds=[(None, None)] * 3 + [(0, None)], method="highs")
    if not res.success or res.x[3] <= 1e-9 * max(1.0, ra, rb):
        return 0.0
    try:
        verts = HalfspaceIntersection(hs, res.x[:3]).intersections
        return float(ConvexHull(verts).volume)
    except (QhullError, ValueError):
        return 0.0


def obb_iou(a: OBB, b: OBB) -> float:
    """3D IoU of two oriented boxes: V(a ∩ b) / (V(a) + V(b) − V(a ∩ b)), exact up to floating point."""
    inter = intersection_volume(a, b)
    union = a.volume + b.volume - inter
    return float(inter / union) if union > 0 else 0.0


def obb_iou_matrix(boxes_a, boxes_b) -> np.ndarray:
    """(A, B) IoU of every pair; pairs whose bounding spheres are disjoint are 0 without clipping."""
    boxes_a, boxes_b = list(boxes_a), list(boxes_b)
    out = np.zeros((len(boxes_a), len(boxes_b)))
    if not boxes_a or not boxes_b:
        return out
    ca, _, ha = stack_obbs(boxes_a)
    cb, _, hb = stack_obbs(boxes_b)
    near = np.linalg.norm(ca[:, None] - cb[None], axis=2) < np.linalg.norm(ha, axis=1)[:, None] + np.linalg.norm(hb, axis=1)[None]
    for i, j in zip(*np.nonzero(near)):
        out[i, j] = obb_iou(boxes_a[i], boxes_b[j])
    return out
