"""Geometric primitives of the synthetic rooms and their surface sampling.

A primitive is a box, a cylinder, a frustum (cone segment) or an ellipsoid with a centre, a
rotation (columns = its local x, y, z axes in world coordinates) and a size tuple:
box (a, b, c) half extents; cylinder (r, h) radius and half height along local z; frustum
(r_bottom, r_top, h); ellipsoid (a, b, c) semi-axes. Surfaces are sampled on jittered grids whose
cell size is the requested spacing, so coverage is even and every face gets at least one sample.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

GOLDEN = np.pi * (3.0 - np.sqrt(5.0))


def rot_z(yaw: float) -> np.ndarray:
    """(3, 3) rotation about the world z axis."""
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def rot_x(a: float) -> np.ndarray:
    """(3, 3) rotation about the x axis."""
    c, s = np.cos(a), np.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


@dataclass(frozen=True, eq=False)
class Prim:
    """One primitive. See the module docstring for ``size``."""

    shape: str
    center: np.ndarray
    R: np.ndarray = field(default_factory=lambda: np.eye(3))
    size: tuple[float, ...] = (0.5, 0.5, 0.5)
    caps: tuple[bool, bool] = (True, True)
    solid: bool = False

    def moved(self, Rw: np.ndarray, t: np.ndarray) -> "Prim":
        """The primitive under x -> Rw x + t."""
        return Prim(self.shape, Rw @ self.center + t, Rw @ self.R, self.size, self.caps, self.solid)

    def span(self, e: np.ndarray) -> tuple[float, float]:
        """(min, max) of x·e − centre·e over the primitive, for a unit world direction ``e``."""
        loc = self.R.T @ e  # direction in local coordinates
        s = np.asarray(self.size)
        if self.shape in ("box", "ellipsoid"):
            x = float(np.abs(loc) @ s) if self.shape == "box" else float(np.sqrt(((loc * s) ** 2).sum()))
            return -x, x
        r0, r1, h = (s[0], s[0], s[1]) if self.shape == "cylinder" else s
        radial = np.sqrt(max(0.0, 1.0 - loc[2] ** 2))
        ends = (-h * loc[2] - r0 * radial, -h * loc[2] + r0 * radial, h * loc[2] - r1 * radial, h * loc[2] + r1 * radial)
        return float(min(ends)), float(max(ends))

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """World axis-aligned (lo (3,), hi (3,)) bounds."""
        sp = np.array([self.span(e) for e in np.eye(3)])
        return self.center + sp[:, 0], self.center + sp[:, 1]

    def area(self) -> float:
        """Surface area in m² (ellipsoid: Knud Thomsen's approximation)."""
        s = self.size
        if self.shape == "box":
            a, b, c = (2 * x for x in s)
            return 2 * (a * b + b * c + c * a)
        if self.shape == "cylinder":
            r, h = s
            return 2 * np.pi * r * 2 * h + np.pi * r * r * sum(self.caps)
        if self.shape == "frustum":
            r0, r1, h = s
            slant = np.hypot(2 * h, r1 - r0)
            return np.pi * (r0 + r1) * slant + np.pi * (r0 * r0 * self.caps[0] + r1 * r1 * self.caps[1])
        a, b, c = s
        p = 1.6075
        return 4 * np.pi * (((a * b) ** p + (a * c) ** p + (b * c) ** p) / 3) ** (1 / p)

    def contains(self, pts: np.ndarray, margin: float = 0.0) -> np.ndarray:
        """(P,) bool: points inside the primitive shrunk by ``margin``."""
        loc = (pts - self.center) @ self.R  # [P, 3] local coordinates
        s = np.asarray(self.size)
        if self.shape == "box":
            return np.all(np.abs(loc) <= s - margin, axis=1)
        if self.shape == "ellipsoid":
            return (((loc / np.maximum(s - margin, 1e-9)) ** 2).sum(1)) <= 1.0
        h = s[-1]
        t = np.clip((loc[:, 2] + h) / (2 * h), 0, 1)
        r = s[0] if self.shape == "cylinder" else s[0] + (s[1] - s[0]) * t
        return (np.hypot(loc[:, 0], loc[:, 1]) <= r - margin) & (np.abs(loc[:, 2]) <= h - margin)

    def to_json(self) -> dict:
        return {
            "shape": self.shape,
            "center": [round(float(x), 6) for x in self.center],
            "R": [[round(float(x), 6) for x in row] for row in self.R],
            "size": [round(float(x), 6) for x in self.size],
            "caps": list(self.caps),
            "solid": self.solid,
        }


@dataclass(frozen=True, eq=False)
class Samples:
    """Surface samples: (P, 3) points, normals, tangents, and (P,) cell sizes along u and v."""

    points: np.ndarray
    normals: np.ndarray
    tangents: np.ndarray
    su: np.ndarray
    sv: np.ndarray

    @staticmethod
    def cat(parts: list["Samples"]) -> "Samples":
        if not parts:
            z3 = np.zeros((0, 3))
            return Samples(z3, z3, z3, np.zeros(0), np.zeros(0))
        return Samples(*(np.concatenate([getattr(p, f) for p in parts]) for f in ("points", "normals", "tangents", "su", "sv")))


def _grid(nu: int, nv: int, rng: np.random.Generator | None, jitter: float) -> tuple[np.ndarray, np.ndarray]:
    """Jittered cell centres in [0, 1]² of an nu × nv grid (flattened)."""
    u, v = np.meshgrid((np.arange(nu) + 0.5) / nu, (np.arange(nv) + 0.5) / nv, indexing="ij")
    u, v = u.ravel(), v.ravel()
    if rng is not None and jitter > 0:
        u = u + rng.uniform(-jitter, jitter, u.shape) / nu
        v = v + rng.uniform(-jitter, jitter, v.shape) / nv
    return u, v


def _plane(c, eu, ev, n, a, b, spacing, rng, jitter) -> Samples:
    nu, nv = max(1, int(np.ceil(2 * a / spacing))), max(1, int(np.ceil(2 * b / spacing)))
    u, v = _grid(nu, nv, rng, jitter)
    pts = c + np.outer((2 * u - 1) * a, eu) + np.outer((2 * v - 1) * b, ev)
    k = len(u)
    return Samples(pts, np.tile(n, (k, 1)), np.tile(eu, (k, 1)), np.full(k, 2 * a / nu), np.full(k, 2 * b / nv))


def _disc(c, eu, ev, n, r, spacing, rng) -> Samples:
    k = max(1, int(round(np.pi * r * r / spacing**2)))
    i = np.arange(k) + 0.5
    rad = r * np.sqrt(i / k)
    th = i * GOLDEN + (rng.uniform(0, 2 * np.pi) if rng is not None else 0.0)
    pts = c + np.outer(rad * np.cos(th), eu) + np.outer(rad * np.sin(th), ev)
    cell = np.sqrt(np.pi * r * r / k)
    return Samples(pts, np.tile(n, (k, 1)), np.tile(eu, (k, 1)), np.full(k, cell), np.full(k, cell))


def _lateral(p: Prim, spacing, rng, jitter) -> Samples:
    r0, r1, h = (p.size[0], p.size[0], p.size[1]) if p.shape == "cylinder" else p.size
    slant = np.hypot(2 * h, r1 - r0)
    nth = max(6, int(np.ceil(np.pi * (r0 + r1) / spacing)))
    nz = max(1, int(np.ceil(slant / spacing)))
    u, v = _grid(nth, nz, rng, jitter)
    th = 2 * np.pi * u
    r = r0 + (r1 - r0) * v
    z = -h + 2 * h * v
    radial = np.stack([np.cos(th), np.sin(th), np.zeros_like(th)], 1)
    tang = np.stack([-np.sin(th), np.cos(th), np.zeros_like(th)], 1)
    pts_l = radial * r[:, None] + np.outer(z, [0, 0, 1.0])
    nrm_l = radial * (2 * h) + np.outer(np.full_like(z, r0 - r1), [0, 0, 1.0])
    nrm_l /= np.linalg.norm(nrm_l, axis=1, keepdims=True)
    pts = pts_l @ p.R.T + p.center
    return Samples(pts, nrm_l @ p.R.T, tang @ p.R.T, 2 * np.pi * r / nth, np.full(len(u), slant / nz))


def _ellipsoid(p: Prim, spacing, rng) -> Samples:
    k = max(8, int(round(p.area() / spacing**2)))
    i = np.arange(k) + 0.5
    zc = 1 - 2 * i / k
    rad = np.sqrt(1 - zc * zc)
    th = i * GOLDEN + (rng.uniform(0, 2 * np.pi) if rng is not None else 0.0)
    unit = np.stack([rad * np.cos(th), rad * np.sin(th), zc], 1)
    s = np.asarray(p.size)
    pts_l = unit * s
    nrm_l = unit / s
    nrm_l /= np.linalg.norm(nrm_l, axis=1, keepdims=True)
    ref = np.where(np.abs(nrm_l[:, 2:3]) < 0.9, [[0, 0, 1.0]], [[1.0, 0, 0]])
    tang = np.cross(ref, nrm_l)
    tang /= np.linalg.norm(tang, axis=1, keepdims=True)
    cell = np.full(k, np.sqrt(p.area() / k))
    return Samples(pts_l @ p.R.T + p.center, nrm_l @ p.R.T, tang @ p.R.T, cell, cell)


def sample_surface(p: Prim, spacing: float, rng: np.random.Generator | None = None, jitter: float = 0.3,
                   skip=None) -> Samples:
    """Samples on the surface of ``p`` at about ``spacing`` metres.

    Args:
        p: the primitive.
        spacing: grid cell size in metres.
        rng: jitter source; None gives the exact (unjittered) cell centres.
        jitter: jitter as a fraction of a cell.
        skip: optional ``skip(center (3,), normal (3,)) -> bool`` dropping whole flat faces
            (faces resting on a support or pressed against a wall).
    """
    out = []
    if p.shape == "box":
        a = np.asarray(p.size)
        for ax in range(3):
            u_ax, v_ax = [i for i in range(3) if i != ax]
            for sgn in (-1.0, 1.0):
                n = sgn * p.R[:, ax]
                c = p.center + n * a[ax]
                if skip is not None and skip(c, n):
                    continue
                out.append(_plane(c, p.R[:, u_ax], p.R[:, v_ax], n, a[u_ax], a[v_ax], spacing, rng, jitter))
    elif p.shape in ("cylinder", "frustum"):
        out.append(_lateral(p, spacing, rng, jitter))
        radii = (p.size[0], p.size[0]) if p.shape == "cylinder" else (p.size[0], p.size[1])
        h = p.size[-1]
        for j, sgn in enumerate((-1.0, 1.0)):
            n = sgn * p.R[:, 2]
            c = p.center + n * h
            if p.caps[j] and not (skip is not None and skip(c, n)):
                out.append(_disc(c, p.R[:, 0], p.R[:, 1], n, radii[j], spacing, rng))
    else:
        out.append(_ellipsoid(p, spacing, rng))
    return Samples.cat(out)
