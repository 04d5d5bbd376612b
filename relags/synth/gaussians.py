"""Gaussians of a synthetic room: flat splats on every visible surface, plus planted floaters.

Surface splats lie in the surface's tangent plane (3DGS: a flat ellipsoid, 2DGS: a surfel) on a
jittered grid; their colour is the part's base colour with smooth texture noise and a little
per-splat noise, stored as SH coefficients of the chosen degree. Objects get a 4× higher density
than the room shell. Floaters are the two kinds MWP targets: low-opacity splats in free space and
opaque splats hidden behind the walls or inside solid objects; their count is
``round(fraction · N_surface / (1 − fraction))``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from relags.synth.layout import OCCLUDERS, Room
from relags.synth.prims import Samples, sample_surface
from relags.scene import SH_C0, GaussianScene

FLOATER_NONE, FLOATER_FREE, FLOATER_HIDDEN = 0, 1, 2


@dataclass(frozen=True, eq=False)
class Labels:
    """Per-Gaussian ground truth, all (N,): object id (−1 floaters), part / subpart ids (−1 floaters),
    floater kind (0 surface, 1 free-space low opacity, 2 hidden)."""

    instance: np.ndarray
    part: np.ndarray
    subpart: np.ndarray
    floater: np.ndarray


def mat_to_quat(R: np.ndarray) -> np.ndarray:
    """(N, 3, 3) rotation matrices -> (N, 4) unit quaternions (w, x, y, z), w ≥ 0."""
    m = R
    t = m[:, 0, 0] + m[:, 1, 1] + m[:, 2, 2]
    q = np.stack([1 + t, 1 + m[:, 0, 0] - m[:, 1, 1] - m[:, 2, 2], 1 - m[:, 0, 0] + m[:, 1, 1] - m[:, 2, 2],
                  1 - m[:, 0, 0] - m[:, 1, 1] + m[:, 2, 2]], 1)  # fmt: skip
    k = np.argmax(q, axis=1)
    out = np.empty((len(m), 4))
    s = np.sqrt(np.maximum(q[np.arange(len(m)), k], 1e-12)) * 2
    for j in range(4):
        sel = k == j
        a = m[sel]
        ss = s[sel]
        if j == 0:
            out[sel] = np.stack([ss / 4, (a[:, 2, 1] - a[:, 1, 2]) / ss, (a[:, 0, 2] - a[:, 2, 0]) / ss, (a[:, 1, 0] - a[:, 0, 1]) / ss], 1)
        elif j == 1:
            out[sel] = np.stack([(a[:, 2, 1] - a[:, 1, 2]) / ss, ss / 4, (a[:, 0, 1] + a[:, 1, 0]) / ss, (a[:, 0, 2] + a[:, 2, 0]) / ss], 1)
        elif j == 2:
            out[sel] = np.stack([(a[:, 0, 2] - a[:, 2, 0]) / ss, (a[:, 0, 1] + a[:, 1, 0]) / ss, ss / 4, (a[:, 1, 2] + a[:, 2, 1]) / ss], 1)
        else:
            out[sel] = np.stack([(a[:, 1, 0] - a[:, 0, 1]) / ss, (a[:, 0, 2] + a[:, 2, 0]) / ss, (a[:, 1, 2] + a[:, 2, 1]) / ss, ss / 4], 1)
    out *= np.where(out[:, :1] < 0, -1.0, 1.0)
    return out / np.linalg.norm(out, axis=1, keepdims=True)


def _skipper(room: Room, oi: int):
    """Face filter of object ``oi``: faces resting on its support or pressed against a wall."""
    obj = room.objects[oi]
    if obj.mount == "shell":
        keep = _shell_inner_normal(room, oi)
        return lambda c, n: float(n @ keep) < 0.99
    rest = min(p.bounds()[0][2] for p in obj.prims())

    def skip(c, n):
        if n[2] < -0.99 and abs(c[2] - rest) < 0.005:
            return True
        for w in room.walls:
            if float(n[:2] @ w.n) < -0.99 and float((c[:2] - w.start) @ w.n) < 0.03:
                return True
        return False

    return skip


def _shell_inner_normal(room: Room, oi: int) -> np.ndarray:
    obj = room.objects[oi]
    if obj.cls == "floor":
        return np.array([0, 0, 1.0])
    if obj.cls == "ceiling":
        return np.array([0, 0, -1.0])
    wall = room.walls[[i for i, o in enumerate(room.objects) if o.cls == "wall"].index(oi)]
    return np.array([wall.n[0], wall.n[1], 0.0])


def _hidden_by_occluders(room: Room, oi: int, pts: np.ndarray) -> np.ndarray:
    """(P,) bool: shell points covered by an occluding object standing on / against them."""
    obj = room.objects[oi]
    out = np.zeros(len(pts), bool)
    if obj.cls not in ("floor", "wall"):
        return out
    n = _shell_inner_normal(room, oi)
    for o in room.objects:
        if o.cls not in OCCLUDERS:
            continue
        lo, hi = _obj_bounds(o)
        if obj.cls == "floor" and lo[2] < 0.01 and o.mount == "floor":
            loc = pts[:, :2] - o.position[:2]
            ca, sa = np.cos(o.yaw), np.sin(o.yaw)
            u, v = loc @ np.array([ca, sa]), loc @ np.array([-sa, ca])
            out |= (np.abs(u) < o.footprint[0] - 0.01) & (np.abs(v) < o.footprint[1] - 0.01)
        elif obj.cls == "wall":
            # distance of the object's back from this wall plane
            plane_d = float(n @ pts[0]) if len(pts) else 0.0
            back = min(float(n @ np.array(c)) for c in _corners(lo, hi)) - plane_d
            if back < 0.03:
                inside = np.all((pts >= lo + 0.01) | (np.abs(n) > 0.5), axis=1) & np.all((pts <= hi - 0.01) | (np.abs(n) > 0.5), axis=1)
                out |= inside
    return out


def _corners(lo, hi):
    return [(x, y, z) for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])]


def _obj_bounds(o) -> tuple[np.ndarray, np.ndarray]:
    b = [p.bounds() for p in o.prims()]
    return np.min([x[0] for x in b], 0), np.max([x[1] for x in b], 0)


def surface_samples(room: Room, spacing_shell: float, spacing_obj: float, rng: np.random.Generator | None):
    """Samples of every visible surface with (object id, part id, subpart id, base colour) per sample.

    Returns:
        Samples, (P,) object ids (1-based), (P,) part ids, (P,) subpart ids, (P, 3) part colours.
    """
    parts, inst, pid, sid, col = [], [], [], [], []
    gp = gs = 0
    for oi, obj in enumerate(room.objects):
        sp = spacing_shell if obj.mount == "shell" else spacing_obj
        skip = _skipper(room, oi)
        prims = obj.prims()
        for part in obj.parts:
            for sub in part.subparts:
                for prim in sub.prims:
                    s = sample_surface(prim, sp, rng, 0.3, skip)
                    if obj.mount == "shell":
                        keep = ~_hidden_by_occluders(room, oi, s.points)
                    else:  # drop samples covered by another primitive of the object (a door on a body)
                        keep = np.ones(len(s.points), bool)
                        for q in prims:
                            if q is not prim and q.shape == "box":
                                keep &= ~q.contains(s.points, margin=-0.003)
                    s = Samples(*(getattr(s, f)[keep] for f in ("points", "normals", "tangents", "su", "sv")))
                    k = len(s.points)
                    parts.append(s)
                    inst.append(np.full(k, oi + 1, np.int32))
                    pid.append(np.full(k, gp, np.int32))
                    sid.append(np.full(k, gs, np.int32))
                    col.append(np.tile(part.color, (k, 1)))
                gs += 1
            gp += 1
    return Samples.cat(parts), np.concatenate(inst), np.concatenate(pid), np.concatenate(sid), np.concatenate(col)


def _texture(rng: np.random.Generator, pts: np.ndarray, inst: np.ndarray) -> np.ndarray:
    """(P,) smooth multiplicative texture in about [0.8, 1.2]: three plane waves per object."""
    n_obj = int(inst.max()) + 1
    k = rng.normal(0, 1, (n_obj, 3, 3))
    k *= (2 * np.pi / rng.uniform(0.08, 0.4, (n_obj, 3)))[..., None] / np.linalg.norm(k, axis=2, keepdims=True)
    ph = rng.uniform(0, 2 * np.pi, (n_obj, 3))
    waves = np.sin(np.einsum("pd,pwd->pw", pts, k[inst]) + ph[inst])  # [P, 3]
    return 1.0 + 0.07 * waves.sum(1)


def build_gaussians(room: Room, rng: np.random.Generator, n_target: int, kind: str, sh_degree: int,
                    floater_fraction: float, hidden_share: float = 0.5, coverage: float = 1.4):
    """The scene's Gaussians and their labels.

    Args:
        room: the laid-out room.
        rng: generator (consumed in a fixed order, so the output is reproducible).
        n_target: approximate number of SURFACE Gaussians.
        kind: ``"3dgs"`` or ``"2dgs"``.
        sh_degree: 0..3.
        floater_fraction: share of floaters among all Gaussians, in [0, 0.5].
        hidden_share: share of the floaters that are hidden (the rest float in free space).
        coverage: splat standard deviation as a multiple of the grid cell.

    Returns:
        (GaussianScene, Labels); surface splats first, then free floaters, then hidden ones.
    """
    area_shell = sum(p.area() for o in room.objects if o.mount == "shell" for p in o.prims()) / 2.0  # one face per slab
    area_obj = sum(p.area() for o in room.objects if o.mount != "shell" for p in o.prims())
    spacing = np.sqrt((area_shell + 4 * area_obj) / max(n_target, 10))
    probe = surface_samples(room, spacing, spacing / 2, None)[0]
    spacing *= np.sqrt(len(probe.points) / max(n_target, 10))
    s, inst, pid, sid, base = surface_samples(room, spacing, spacing / 2, rng)
    n_s = len(s.points)
    rgb = np.clip(base * _texture(rng, s.points, inst - 1)[:, None] + rng.normal(0, 0.015, base.shape), 0.01, 0.99)
    bit = np.cross(s.normals, s.tangents)
    R = np.stack([s.tangents, bit, s.normals], axis=2)  # columns t, b, n  # [P, 3, 3]
    su, sv = coverage * s.su, coverage * s.sv
    scales = np.stack([su, sv], 1) if kind == "2dgs" else np.stack([su, sv, 0.08 * np.minimum(su, sv)], 1)
    opac = rng.uniform(0.95, 0.99, n_s)

    n_f = int(round(floater_fraction * n_s / (1.0 - floater_fraction))) if floater_fraction > 0 else 0
    n_hidden = int(round(hidden_share * n_f))
    n_free = n_f - n_hidden
    fm, fs, fo, fc = _free_floaters(room, rng, n_free, spacing)
    hm, hs, ho, hc = _hidden_floaters(room, rng, n_hidden, spacing)
    fq = _random_quats(rng, n_free + n_hidden)
    fsc = np.concatenate([fs, hs])
    if kind == "2dgs":
        fsc = fsc[:, :2]

    means = np.concatenate([s.points, fm, hm]).astype(np.float32)
    quats = np.concatenate([mat_to_quat(R), fq]).astype(np.float32)
    sc = np.concatenate([scales, fsc]).astype(np.float32)
    op = np.concatenate([opac, fo, ho]).astype(np.float32)
    colors = np.concatenate([rgb, fc, hc])
    K = (sh_degree + 1) ** 2
    sh = np.zeros((len(means), K, 3), np.float32)
    sh[:, 0, :] = (colors - 0.5) / SH_C0
    if K > 1:
        sh[:, 1:, :] = rng.normal(0, 0.03, (len(means), K - 1, 3))
    scene = GaussianScene(means=means, scales=sc, quats=quats, opacities=op, sh=sh, kind=kind)
    neg = np.full(n_f, -1, np.int32)
    labels = Labels(
        instance=np.concatenate([inst, neg]),
        part=np.concatenate([pid, neg]),
        subpart=np.concatenate([sid, neg]),
        floater=np.concatenate([np.zeros(n_s, np.uint8), np.full(n_free, FLOATER_FREE, np.uint8), np.full(n_hidden, FLOATER_HIDDEN, np.uint8)]),
    )
    return scene, labels


def _random_quats(rng, n) -> np.ndarray:
    q = rng.normal(0, 1, (n, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    return q * np.where(q[:, :1] < 0, -1.0, 1.0)


def _free_floaters(room: Room, rng, n: int, spacing: float):
    """Low-opacity blobs in the free air of the room (log-uniform opacity in [0.001, 0.05])."""
    W, D, H = room.size
    m = rng.uniform([0.1, 0.1, 0.1], [W - 0.1, D - 0.1, H - 0.1], (n, 3))
    sc = np.repeat(rng.uniform(0.5, 2.0, (n, 1)) * spacing, 3, axis=1) * rng.uniform(0.5, 1.0, (n, 3))
    op = np.exp(rng.uniform(np.log(1e-3), np.log(5e-2), n))
    col = rng.uniform(0.2, 0.9, (n, 3))
    return m, sc, op, col


def _hidden_floaters(room: Room, rng, n: int, spacing: float):
    """Opaque small splats behind the walls (outside the room) and inside solid primitives."""
    W, D, H = room.size
    r = np.minimum(0.2 * spacing, 0.02)
    margin = 3 * r + 0.01  # the whole 3σ splat stays inside
    solids = [p for o in room.objects if o.mount != "shell" for p in o.prims() if p.solid and min(p.size) > margin + 0.005]
    n_in = n // 2 if solids else 0
    pts = []
    if n_in:
        vols = np.array([np.prod(p.size) for p in solids])
        which = rng.choice(len(solids), n_in, p=vols / vols.sum())
        for j in range(len(solids)):
            k = int((which == j).sum())
            if not k:
                continue
            p = solids[j]
            got = np.zeros((0, 3))
            while len(got) < k:
                lo, hi = p.bounds()
                cand = rng.uniform(lo, hi, (4 * k + 8, 3))
                got = np.concatenate([got, cand[p.contains(cand, margin)]])
            pts.append(got[:k])
    n_out = n - n_in
    side = rng.integers(0, 4, n_out)
    depth = rng.uniform(0.1 + 3 * r + 0.02, 0.6, n_out)
    along = rng.uniform(0.08, 0.92, n_out)  # away from the corners, where two faces' edges meet
    z = rng.uniform(0.25, H - 0.25, n_out)
    out = np.zeros((n_out, 3))
    for k, w in enumerate(room.walls):
        sel = side == k
        xy = w.start + np.outer(along[sel] * w.length, w.e) - np.outer(depth[sel], w.n)
        out[sel] = np.column_stack([xy, z[sel]])
    pts.append(out)
    m = np.concatenate(pts) if pts else np.zeros((0, 3))
    sc = np.full((n, 3), r) * rng.uniform(0.5, 1.0, (n, 3))
    op = rng.uniform(0.3, 0.95, n)
    col = rng.uniform(0.1, 0.9, (n, 3))
    return m, sc, op, col
