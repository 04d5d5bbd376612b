"""3DSSG relations of a synthetic room, derived from the placed geometry (never from the layout plan).

Every object's surface is sampled densely (3 cm, unjittered); the rules below read only those
points, their normals, the wall planes and the floor height. ``s p o`` reads "s is p o".

- supported by + standing on | lying on: ≥ 30 % of s's bottom points lie within 3 cm (xy) of an
  upward-facing point of o at s's bottom height (± 1 cm) — or s's bottom is at the floor (z = 0).
  Lying when s's height < 0.35 × its largest horizontal extent, else standing.
- part of (wall): s touches the wall plane and lies entirely within 2.5 cm in front of it (doors,
  windows). hanging on (wall): s touches the wall (≤ 3 cm), is not part of it and has no support.
  attached to: s touches a wall (≤ 3 cm) while standing on something, or touches another object
  (points ≤ 2 cm apart) without support between them.
- inside: s's box lies in o's box (in o's yaw frame, ± 1 cm) and o has surface above s's top and
  below s's bottom within s's footprint (a shelf compartment).
- close by: surfaces 2 cm .. 0.5 m apart with no contact relation between the two.
- left / right / front / behind, w.r.t. the reference view (its horizontal right and forward
  axes): for pairs ≤ 1 m apart without support or inside between them, along the dominant
  centre offset when the two boxes' projections on that axis are disjoint; front = nearer the
  viewer.
- bigger than / smaller than: box volume ratio ≥ 2, among pairs that have any relation above.
- higher than / lower than: pairs ≤ 1.5 m apart whose z ranges are disjoint by more than 1 cm.
- same as: same class and box half extents equal within 1 cm.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from relags.synth.layout import Room
from relags.synth.prims import Samples, rot_z, sample_surface

TOL = 0.01
REL_SPACING = 0.03


@dataclass(frozen=True, eq=False)
class ObjGeom:
    """Dense surface points of one object and its yaw-aligned box (centre, rotation, half extents)."""

    points: np.ndarray
    normals: np.ndarray
    center: np.ndarray
    R: np.ndarray
    half: np.ndarray
    lo: np.ndarray
    hi: np.ndarray

    @property
    def volume(self) -> float:
        return float(8 * np.prod(np.maximum(self.half, 1e-3)))


def object_geometry(room: Room) -> dict[int, ObjGeom]:
    """Object id (1-based) -> dense geometry, for every object that is not floor/ceiling/wall."""
    out = {}
    for i, o in enumerate(room.objects):
        if o.mount == "shell":
            continue
        s = Samples.cat([sample_surface(p, REL_SPACING, None) for p in o.prims()])
        R = rot_z(o.yaw)
        # exact box in the object's yaw frame: spans of every primitive along the frame's axes
        sp = np.array([[np.asarray(p.span(R[:, k])) + p.center @ R[:, k] for k in range(3)] for p in o.prims()])  # [Q, 3, 2]
        lo, hi = sp[:, :, 0].min(0), sp[:, :, 1].max(0)
        b = [p.bounds() for p in o.prims()]
        wlo, whi = np.min([x[0] for x in b], 0), np.max([x[1] for x in b], 0)
        out[i + 1] = ObjGeom(s.points, s.normals, R @ ((lo + hi) / 2), R, (hi - lo) / 2, wlo, whi)
    return out


def _supported(gs: ObjGeom, go: ObjGeom | None) -> bool:
    zb = gs.lo[2]
    if go is None:  # the floor
        return abs(zb) <= TOL
    bottom = gs.points[gs.points[:, 2] <= zb + 0.02]
    up = go.points[(go.normals[:, 2] > 0.9) & (np.abs(go.points[:, 2] - zb) <= TOL)]
    if len(up) == 0 or len(bottom) == 0:
        return False
    d, _ = cKDTree(up[:, :2]).query(bottom[:, :2])
    return float(np.mean(d <= 0.03)) >= 0.3


def _inside(gs: ObjGeom, go: ObjGeom) -> bool:
    s, o = gs.points @ go.R, go.points @ go.R
    slo, shi, olo, ohi = s.min(0), s.max(0), o.min(0), o.max(0)
    if np.any(slo < olo - TOL) or np.any(shi > ohi + TOL):
        return False
    foot = np.all((o[:, :2] >= slo[:2]) & (o[:, :2] <= shi[:2]), axis=1)
    return bool(np.any(foot & (o[:, 2] > shi[2])) and np.any(foot & (o[:, 2] < slo[2] + TOL)))


def reference_axes(viewmat: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Horizontal unit (right, forward) axes of a world-to-camera matrix."""
    R = np.asarray(viewmat)[:3, :3]
    right, fwd = R[0].copy(), R[2].copy()
    right[2] = fwd[2] = 0.0
    return right / np.linalg.norm(right), fwd / np.linalg.norm(fwd)


def _direction(gs: ObjGeom, go: ObjGeom, right: np.ndarray, fwd: np.ndarray) -> str | None:
    cs, co = (gs.lo + gs.hi) / 2, (go.lo + go.hi) / 2
    dr, df = float((cs - co) @ right), float((cs - co) @ fwd)
    if abs(dr) >= abs(df):
        ps, po = gs.points @ right, go.points @ right
        if ps.max() < po.min() or po.max() < ps.min():
            return "left" if dr < 0 else "right"
        return None
    ps, po = gs.points @ fwd, go.points @ fwd
    if ps.max() < po.min() or po.max() < ps.min():
        return "front" if df < 0 else "behind"
    return None


def _add_pair_relations(rels: set, room: Room, x: int, y: int, gx: ObjGeom, gy: ObjGeom, dist: float, sup: bool,
                        right: np.ndarray, fwd: np.ndarray) -> None:  # fmt: skip
    """Add the (x, y, predicate) triples of the ordered pair (x, y): inside, attached, close by, direction,
    height and same-as (``dist``: their closest points' distance; ``sup``: one supports the other)."""
    inside = _inside(gx, gy)
    if inside:
        rels.add((x, y, "inside"))
    if dist <= 0.02 and not sup:
        rels.add((x, y, "attached to"))
    if 0.02 < dist <= 0.5 and not sup and not inside and not _inside(gy, gx):
        rels.add((x, y, "close by"))
    if dist <= 1.0 and not sup and not _inside(gx, gy) and not _inside(gy, gx):
        d = _direction(gx, gy, right, fwd)
        if d:
            rels.add((x, y, d))
    if dist <= 1.5:
        if gx.lo[2] > gy.hi[2] + TOL:
            rels.add((x, y, "higher than"))
        elif gx.hi[2] < gy.lo[2] - TOL:
            rels.add((x, y, "lower than"))
    if room.objects[x - 1].cls == room.objects[y - 1].cls and np.allclose(np.sort(gx.half), np.sort(gy.half), atol=0.01):
        rels.add((x, y, "same as"))


def derive_relations(room: Room, geom: dict[int, ObjGeom], ref_viewmat: np.ndarray) -> list[tuple[int, int, str]]:
    """All (subject id, object id, predicate name) triples, sorted, ids as in objects.json.

    Args:
        room: the room; its floor, walls and objects define the ids (list position + 1).
        geom: :func:`object_geometry` of the room.
        ref_viewmat: (4, 4) world-to-camera matrix of the reference view for left/right/front/behind.
    """
    floor_id = 1 + [o.cls for o in room.objects].index("floor")
    wall_ids = [i + 1 for i, o in enumerate(room.objects) if o.cls == "wall"]
    rels: set[tuple[int, int, str]] = set()
    ids = sorted(geom)
    support: dict[int, set[int]] = {i: set() for i in ids}
    trees = {i: cKDTree(geom[i].points) for i in ids}

    def add_support(s, o):
        g = geom[s]
        height, horiz = g.hi[2] - g.lo[2], 2 * g.half[:2].max()
        rels.update({(s, o, "supported by"), (s, o, "lying on" if height < 0.35 * horiz else "standing on")})
        support[s].add(o)

    for s in ids:
        if _supported(geom[s], None):
            add_support(s, floor_id)
        for o in ids:
            if o != s and _supported(geom[s], geom[o]):
                add_support(s, o)
    for s in ids:
        for wid, w in zip(wall_ids, room.walls):
            d = (geom[s].points[:, :2] - w.start) @ w.n
            if d.min() > 0.03:
                continue
            if d.max() <= 0.025:
                rels.add((s, wid, "part of"))
            elif not support[s]:
                rels.add((s, wid, "hanging on"))
            else:
                rels.add((s, wid, "attached to"))
    right, fwd = reference_axes(ref_viewmat)
    for a_i, s in enumerate(ids):
        for o in ids[a_i + 1 :]:
            dist = float(trees[s].query(geom[o].points, k=1)[0].min())
            sup = o in support[s] or s in support[o]
            for x, y in ((s, o), (o, s)):
                _add_pair_relations(rels, room, x, y, geom[x], geom[y], dist, sup, right, fwd)
    related = {(x, y) for x, y, _ in rels} | {(y, x) for x, y, _ in rels}
    for x, y in sorted(related):
        if x in geom and y in geom:
            r = geom[x].volume / geom[y].volume
            if r >= 2:
                rels.add((x, y, "bigger than"))
            elif r <= 0.5:
                rels.add((x, y, "smaller than"))
    return sorted(rels)
