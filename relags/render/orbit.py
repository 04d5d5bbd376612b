"""Orbit cameras around a point: views for scenes that ship without cameras (and for benchmarks)."""

from __future__ import annotations

import numpy as np

from relags.scene import Camera


def look_at(eye: np.ndarray, target: np.ndarray, up: np.ndarray = np.array([0.0, 0.0, 1.0])) -> np.ndarray:
    """(4, 4) float64 world-to-camera (OpenCV: x right, y down, z forward) from ``eye`` towards ``target``."""
    eye, target, up = (np.asarray(v, np.float64) for v in (eye, target, up))
    z = target - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, up)
    if np.linalg.norm(x) < 1e-9:  # looking along ``up``
        x = np.cross(z, np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0]))
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    V = np.eye(4)
    V[:3, :3] = np.stack([x, y, z])
    V[:3, 3] = -V[:3, :3] @ eye
    return V


def orbit_cameras(
    center: np.ndarray,
    radius: float,
    n_views: int,
    width: int = 640,
    height: int = 480,
    fov_deg: float = 60.0,
    elevations_deg: tuple[float, ...] = (20.0,),
    up: np.ndarray = np.array([0.0, 0.0, 1.0]),
) -> list[Camera]:
    """``n_views`` cameras on circles of ``radius`` around ``center`` (about ``up``), all looking at it.

    Views are spread evenly in azimuth and cycle through ``elevations_deg``; the horizontal field of
    view is ``fov_deg`` and the principal point the image centre.
    """
    center = np.asarray(center, np.float64)
    up = np.asarray(up, np.float64) / np.linalg.norm(up)
    a = np.cross(up, [1.0, 0.0, 0.0] if abs(up[0]) < 0.9 else [0.0, 1.0, 0.0])
    a /= np.linalg.norm(a)
    b = np.cross(up, a)
    f = 0.5 * width / np.tan(np.radians(fov_deg) / 2)
    K = np.array([[f, 0.0, width / 2], [0.0, f, height / 2], [0.0, 0.0, 1.0]])
    cams = []
    for i in range(n_views):
        az = 2 * np.pi * i / max(n_views, 1)
        el = np.radians(elevations_deg[i % len(elevations_deg)])
        eye = center + radius * (np.cos(el) * (np.cos(az) * a + np.sin(az) * b) + np.sin(el) * up)
        cams.append(Camera(look_at(eye, center, up), K.copy(), int(width), int(height), f"orbit_{i:04d}"))
    return cams
