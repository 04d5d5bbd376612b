"""Cameras of a synthetic room: views from around the room's edge and from inside it.

Each camera stands at eye height, alternating between a ring near the walls and an inner ring,
and looks at one of the room's objects (cycling through them) with a downward pitch. Positions
inside or too close to an object's box are rejected. Intrinsics: pinhole, principal point at the
image centre (as ``cameras.json`` assumes), horizontal field of view of 75°.
"""

from __future__ import annotations

import numpy as np

from relags.render.orbit import look_at
from relags.scene import Camera
from relags.synth.gaussians import _obj_bounds
from relags.synth.layout import Room


def make_cameras(room: Room, rng: np.random.Generator, n_views: int, width: int, height: int, hfov_deg: float = 75.0) -> list[Camera]:
    """``n_views`` cameras named ``frame_00000``, ``frame_00001``, ...

    Args:
        room: the furnished room.
        rng: generator.
        n_views: number of views V.
        width, height: image size in pixels.
        hfov_deg: horizontal field of view.
    """
    W, D, H = room.size
    fx = width / (2 * np.tan(np.radians(hfov_deg) / 2))
    K = np.array([[fx, 0, width / 2], [0, fx, height / 2], [0, 0, 1.0]])
    boxes = [_obj_bounds(o) for o in room.objects if o.mount != "shell"]
    targets = [0.5 * (lo + hi) for lo, hi in boxes if (hi - lo).max() > 0.15] or [np.array([W / 2, D / 2, 0.6])]
    order = rng.permutation(len(targets))
    cams = []
    phase = rng.uniform(0, 2 * np.pi)
    for i in range(n_views):
        for attempt in range(50):
            ring = 0.82 if i % 2 == 0 else 0.45
            ang = phase + 2 * np.pi * i / n_views + rng.uniform(-0.25, 0.25) + 0.3 * attempt
            eye = np.array([W / 2 + ring * (W / 2 - 0.35) * np.cos(ang), D / 2 + ring * (D / 2 - 0.35) * np.sin(ang), rng.uniform(1.3, 1.85)])
            if not any(np.all(eye > lo - 0.35) and np.all(eye < hi + 0.35) for lo, hi in boxes):
                break
        tgt = 0.7 * targets[order[i % len(targets)]] + 0.3 * np.array([W / 2, D / 2, 0.5])
        tgt = tgt + rng.normal(0, 0.1, 3)
        if np.linalg.norm((tgt - eye)[:2]) < 0.8:  # too steep: look across the room instead
            tgt = np.array([W - eye[0], D - eye[1], 0.6])
        cams.append(Camera(viewmat=look_at(eye, tgt), K=K.copy(), width=width, height=height, name=f"frame_{i:05d}"))
    return cams
