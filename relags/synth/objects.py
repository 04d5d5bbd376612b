"""The parametric object library of the synthetic rooms: objects made of parts made of subparts.

Each builder returns an :class:`Obj` in its LOCAL frame: origin at the centre of its footprint on
the floor (bottom at z = 0), front towards +y, back towards −y. A part's subparts are its
primitives grouped by name (a table's "table legs" part has four "table leg" subparts); a part
without sub-structure has one subpart that is the part itself. Class names are 3DSSG classes;
part and subpart names are free text. ``supports`` are the surfaces other objects may be put on
(table tops, shelf boards, mattresses): they guide placement only; relations are derived from the
placed geometry afterwards.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from relags.synth.prims import Prim, rot_x, rot_z

WOOD = [(0.55, 0.38, 0.22), (0.68, 0.50, 0.32), (0.40, 0.27, 0.16), (0.78, 0.66, 0.48)]
PAINT = [(0.85, 0.85, 0.82), (0.30, 0.35, 0.45), (0.62, 0.20, 0.18), (0.25, 0.45, 0.35), (0.90, 0.75, 0.30)]
FABRIC = [(0.35, 0.40, 0.60), (0.55, 0.25, 0.30), (0.45, 0.45, 0.42), (0.25, 0.50, 0.55), (0.70, 0.60, 0.45)]
METAL = [(0.15, 0.15, 0.17), (0.60, 0.62, 0.65), (0.35, 0.35, 0.38)]
DARK = [(0.06, 0.07, 0.09)]
CERAMIC = [(0.92, 0.92, 0.90), (0.80, 0.30, 0.25), (0.25, 0.40, 0.75), (0.95, 0.80, 0.35)]
GREEN = [(0.20, 0.50, 0.18), (0.30, 0.58, 0.25), (0.15, 0.40, 0.20)]
TERRACOTTA = [(0.70, 0.38, 0.25), (0.50, 0.45, 0.42)]
PAPER = [(0.80, 0.20, 0.20), (0.20, 0.35, 0.70), (0.85, 0.75, 0.30), (0.30, 0.60, 0.35), (0.60, 0.30, 0.60)]
SHELL_COLORS = {"wall": [(0.86, 0.84, 0.78), (0.78, 0.82, 0.84), (0.88, 0.80, 0.70)],
         "floor": [(0.55, 0.42, 0.30), (0.45, 0.45, 0.47), (0.70, 0.60, 0.48)]}  # fmt: skip


@dataclass(eq=False)
class Subpart:
    name: str
    prims: list[Prim]


@dataclass(eq=False)
class Part:
    name: str
    subparts: list[Subpart]
    color: tuple[float, float, float]


@dataclass(frozen=True, eq=False)
class Surface:
    """A placement surface: centre (3,), yaw, half extents (a, b), free height above it."""

    center: np.ndarray
    yaw: float
    half: tuple[float, float]
    clearance: float
    kind: str = "top"


@dataclass(eq=False)
class Obj:
    """An object. ``mount``: ``floor`` | ``wall`` | ``inwall`` | ``surface``; ``footprint`` local half extents."""

    cls: str
    parts: list[Part]
    footprint: tuple[float, float]
    height: float
    mount: str = "floor"
    supports: list[Surface] = field(default_factory=list)
    yaw: float = 0.0
    position: np.ndarray = field(default_factory=lambda: np.zeros(3))

    def placed(self, yaw: float, position: np.ndarray) -> "Obj":
        """A copy rotated by ``yaw`` about z and moved so the local origin lands on ``position``."""
        Rw, t = rot_z(yaw), np.asarray(position, float)
        parts = [Part(p.name, [Subpart(s.name, [q.moved(Rw, t) for q in s.prims]) for s in p.subparts], p.color)
                 for p in self.parts]  # fmt: skip
        sups = [Surface(Rw @ s.center + t, s.yaw + yaw, s.half, s.clearance, s.kind) for s in self.supports]
        return Obj(self.cls, parts, self.footprint, self.height, self.mount, sups, yaw, t)

    def prims(self) -> list[Prim]:
        return [q for p in self.parts for s in p.subparts for q in s.prims]


def _box(c, half, R=None, solid=False) -> Prim:
    return Prim("box", np.asarray(c, float), np.eye(3) if R is None else R, tuple(float(h) for h in half), solid=solid)


def _cyl(c, r, h, R=None, caps=(True, True), solid=False) -> Prim:
    return Prim("cylinder", np.asarray(c, float), np.eye(3) if R is None else R, (float(r), float(h)), caps, solid)


def _pick(rng, palette):
    base = np.asarray(palette[int(rng.integers(len(palette)))])
    return tuple(np.clip(base + rng.normal(0, 0.03, 3), 0.02, 0.98).round(4).tolist())


def _u(rng, lo, hi) -> float:
    return float(rng.uniform(lo, hi))


def _legs(name, a, b, inset, w, h, z0=0.0) -> list[Subpart]:
    return [Subpart(name, [_box((sx * (a - inset), sy * (b - inset), z0 + h / 2), (w / 2, w / 2, h / 2))])
            for sx in (-1, 1) for sy in (-1, 1)]  # fmt: skip


def table(rng, cls="table") -> Obj:
    a, b = _u(rng, 0.5, 0.8), _u(rng, 0.35, 0.45)
    if cls == "coffee table":
        a, b = _u(rng, 0.4, 0.55), _u(rng, 0.25, 0.35)
    h = _u(rng, 0.72, 0.76) if cls != "coffee table" else _u(rng, 0.4, 0.46)
    t = 0.04
    wood = _pick(rng, WOOD)
    top = Part(f"{cls} top", [Subpart(f"{cls} top", [_box((0, 0, h - t / 2), (a, b, t / 2))])], wood)
    legs = Part(f"{cls} legs", _legs(f"{cls} leg", a, b, 0.06, 0.05, h - t), _pick(rng, WOOD + METAL))
    sup = Surface(np.array([0, 0, h]), 0.0, (a, b), 1.2)
    return Obj(cls, [top, legs], (a, b), h, supports=[sup])


def desk(rng) -> Obj:
    a, b, h, t = _u(rng, 0.6, 0.8), _u(rng, 0.3, 0.38), _u(rng, 0.72, 0.76), 0.035
    col = _pick(rng, WOOD + PAINT[:2])
    top = Part("desk top", [Subpart("desk top", [_box((0, 0, h - t / 2), (a, b, t / 2))])], col)
    legs = Part("desk legs", _legs("desk leg", a, b, 0.05, 0.05, h - t), _pick(rng, METAL))
    dw = 0.2
    drawer = Part("desk drawer", [Subpart("desk drawer", [_box((a - 0.1 - dw, 0.0, h - t - 0.08), (dw, b - 0.08, 0.08), solid=True)])],
                  _pick(rng, PAINT))  # fmt: skip
    return Obj("desk", [top, legs, drawer], (a, b), h, supports=[Surface(np.array([0, 0, h]), 0.0, (a, b), 1.2)])


def chair(rng, template=None) -> Obj:
    if template is not None:
        return template
    a, sh, t = _u(rng, 0.2, 0.24), _u(rng, 0.44, 0.48), 0.04
    bh = _u(rng, 0.38, 0.48)
    seat = Part("chair seat", [Subpart("chair seat", [_box((0, 0, sh - t / 2), (a, a, t / 2))])], _pick(rng, FABRIC + WOOD))
    back = Part("chair back", [Subpart("chair back", [_box((0, -a + 0.02, sh + bh / 2), (a, 0.02, bh / 2))])], _pick(rng, WOOD + FABRIC))
    legs = Part("chair legs", _legs("chair leg", a, a, 0.03, 0.035, sh - t), _pick(rng, METAL + WOOD))
    return Obj("chair", [seat, back, legs], (a, a), sh + bh)


def sofa(rng) -> Obj:
    a, b = _u(rng, 0.85, 1.1), _u(rng, 0.4, 0.47)
    arm = 0.1
    base_h, seat_t, back_h = 0.25, 0.15, _u(rng, 0.8, 0.9)
    fab = _pick(rng, FABRIC)
    base = Part("sofa base", [Subpart("sofa base", [_box((0, 0, base_h / 2), (a, b, base_h / 2), solid=True)])], fab)
    ca = (a - arm) / 2
    cush = [Subpart("seat cushion", [_box((sx * ca, 0.08, base_h + seat_t / 2), (ca - 0.005, b - 0.08, seat_t / 2), solid=True)])
            for sx in (-1, 1)]  # fmt: skip
    seat = Part("sofa seat", cush, _pick(rng, FABRIC))
    back = Part("sofa backrest", [Subpart("sofa backrest", [_box((0, -b + 0.08, (base_h + back_h) / 2 + 0.0),
                                                                   (a - arm, 0.08, (back_h - base_h) / 2), solid=True)])], fab)  # fmt: skip
    arms = Part("sofa armrests", [Subpart("sofa armrest", [_box((sx * (a - arm / 2), 0, (base_h + 0.6) / 2), (arm / 2, b, (0.6 - base_h) / 2), solid=True)])
                                  for sx in (-1, 1)], fab)  # fmt: skip
    return Obj("sofa", [base, seat, back, arms], (a, b), back_h)


def bed(rng) -> Obj:
    a, b = _u(rng, 0.7, 0.8), _u(rng, 0.95, 1.05)  # width along x, length along y (head at −y)
    fh, mt = 0.3, 0.2
    frame = Part("bed frame", [Subpart("bed frame", [_box((0, 0, fh / 2), (a, b, fh / 2), solid=True)])], _pick(rng, WOOD))
    matt = Part("mattress", [Subpart("mattress", [_box((0, 0.02, fh + mt / 2), (a - 0.03, b - 0.06, mt / 2), solid=True)])],
                _pick(rng, [(0.92, 0.92, 0.95), (0.85, 0.88, 0.95)]))  # fmt: skip
    hb_h = _u(rng, 0.9, 1.1)
    head = Part("headboard", [Subpart("headboard", [_box((0, -b - 0.03, hb_h / 2), (a, 0.03, hb_h / 2), solid=True)])], _pick(rng, WOOD))
    sup = Surface(np.array([0, -b + 0.35, fh + mt]), 0.0, (a - 0.1, 0.25), 0.6, "bed")
    return Obj("bed", [frame, matt, head], (a, b + 0.06), hb_h, supports=[sup])


def nightstand(rng) -> Obj:
    a, b, h = _u(rng, 0.2, 0.25), _u(rng, 0.18, 0.22), _u(rng, 0.5, 0.6)
    col = _pick(rng, WOOD + PAINT)
    body = Part("nightstand body", [Subpart("nightstand body", [_box((0, 0, h / 2), (a, b, h / 2), solid=True)])], col)
    drw = Part("nightstand drawer", [Subpart("nightstand drawer", [_box((0, b + 0.008, h * 0.72), (a - 0.03, 0.008, h * 0.16))])],
               _pick(rng, PAINT))  # fmt: skip
    return Obj("nightstand", [body, drw], (a, b + 0.016), h, supports=[Surface(np.array([0, 0, h]), 0.0, (a, b), 0.8)])


def bookshelf(rng) -> Obj:
    a, b, h = _u(rng, 0.4, 0.5), 0.16, _u(rng, 1.5, 1.9)
    t = 0.025
    k = int(rng.integers(3, 5))
    col = _pick(rng, WOOD)
    sides = Part("bookshelf sides", [Subpart("side panel", [_box((sx * (a - t / 2), 0, h / 2), (t / 2, b, h / 2))]) for sx in (-1, 1)], col)
    back = Part("bookshelf back", [Subpart("bookshelf back", [_box((0, -b + 0.005, h / 2), (a - t, 0.005, h / 2))])], col)
    zs = np.linspace(0.05, h - t / 2, k + 1)
    boards = Part("shelf boards", [Subpart("shelf board", [_box((0, 0.005, z), (a - t, b - 0.005, t / 2))]) for z in zs], col)
    gap = zs[1] - zs[0] - t
    sups = [Surface(np.array([0, 0.01, z + t / 2]), 0.0, (a - t, b - 0.02), gap - 0.01, "shelf") for z in zs[:-1]]
    sups.append(Surface(np.array([0, 0.0, zs[-1] + t / 2]), 0.0, (a - t, b - 0.01), 0.8, "top"))
    return Obj("bookshelf", [sides, back, boards], (a, b), h, supports=sups)


def cabinet(rng, cls="cabinet") -> Obj:
    if cls == "wardrobe":
        a, b, h = _u(rng, 0.45, 0.6), _u(rng, 0.28, 0.32), _u(rng, 1.9, 2.1)
    else:
        a, b, h = _u(rng, 0.4, 0.6), _u(rng, 0.22, 0.28), _u(rng, 0.8, 0.95)
    col = _pick(rng, WOOD + PAINT)
    body = Part(f"{cls} body", [Subpart(f"{cls} body", [_box((0, 0, h / 2), (a, b, h / 2), solid=True)])], col)
    doors = Part(f"{cls} doors", [Subpart(f"{cls} door", [_box((sx * a / 2, b + 0.012, h / 2), (a / 2 - 0.01, 0.012, h / 2 - 0.02))])
                                  for sx in (-1, 1)], _pick(rng, PAINT + WOOD))  # fmt: skip
    handles = Part(f"{cls} handles", [Subpart(f"{cls} handle", [_box((sx * 0.06, b + 0.032, h * 0.55), (0.01, 0.008, 0.06))])
                                      for sx in (-1, 1)], _pick(rng, METAL))  # fmt: skip
    return Obj(cls, [body, doors, handles], (a, b + 0.04), h, supports=[Surface(np.array([0, 0, h]), 0.0, (a, b), 0.6)])


def lamp(rng, floor=False) -> Obj:
    pole_h = _u(rng, 1.2, 1.5) if floor else _u(rng, 0.25, 0.35)
    rb = 0.14 if floor else 0.07
    base = Part("lamp base", [Subpart("lamp base", [_cyl((0, 0, 0.015), rb, 0.015)])], _pick(rng, METAL))
    pole = Part("lamp pole", [Subpart("lamp pole", [_cyl((0, 0, 0.03 + pole_h / 2), 0.012, pole_h / 2, caps=(False, False))])], _pick(rng, METAL))
    r0, r1, sh = (0.22, 0.14, 0.14) if floor else (0.12, 0.08, 0.09)
    z = 0.03 + pole_h + sh - 0.02
    shade = Part("lamp shade", [Subpart("lamp shade", [Prim("frustum", np.array([0, 0, z]), np.eye(3), (r0, r1, sh), (False, False))])],
                 _pick(rng, [(0.95, 0.90, 0.75), (0.85, 0.80, 0.70), (0.90, 0.55, 0.30)]))  # fmt: skip
    return Obj("lamp", [base, pole, shade], (r0, r0), z + sh, mount="floor" if floor else "surface")


def plant(rng, small=False) -> Obj:
    s = 0.6 if small else 1.0
    r0, r1, h = 0.09 * s, 0.12 * s, 0.2 * s
    pot_col = _pick(rng, TERRACOTTA)
    pot = Prim("frustum", np.array([0, 0, h / 2]), np.eye(3), (r0, r1, h / 2), (False, False))
    soil = _cyl((0, 0, h - 0.01 * s), r1 * 0.95, 0.004, caps=(False, True))
    pot_p = Part("plant pot", [Subpart("pot", [pot]), Subpart("soil", [soil])], pot_col)
    n = int(rng.integers(3, 6))
    leaves = []
    for i in range(n):
        ang = 2 * np.pi * i / n + _u(rng, -0.3, 0.3)
        rr = 0.07 * s
        c = (rr * np.cos(ang), rr * np.sin(ang), h + _u(rng, 0.12, 0.28) * s)
        R = rot_z(ang) @ rot_x(_u(rng, -0.5, 0.5))
        leaves.append(Subpart("leaf", [Prim("ellipsoid", np.asarray(c, float), R, (0.09 * s, 0.05 * s, 0.1 * s))]))
    top = max(lf.prims[0].bounds()[1][2] for lf in leaves)
    return Obj("plant", [pot_p, Part("plant leaves", leaves, _pick(rng, GREEN))], (0.17 * s, 0.17 * s), top,
               mount="surface" if small else "floor")  # fmt: skip


def monitor(rng) -> Obj:
    a, c = _u(rng, 0.24, 0.3), _u(rng, 0.15, 0.18)
    z = 0.14 + c
    black = _pick(rng, DARK + METAL[:1])
    screen = Part("monitor screen", [Subpart("bezel", [_box((0, 0, z), (a, 0.015, c))]),
                                     Subpart("display", [_box((0, 0.0165, z), (a - 0.015, 0.0015, c - 0.015))])], black)  # fmt: skip
    stand = Part("monitor stand", [Subpart("stand neck", [_box((0, -0.03, 0.085), (0.025, 0.01, 0.075))]),
                                   Subpart("stand base", [_box((0, -0.01, 0.005), (0.1, 0.07, 0.005))])], _pick(rng, METAL))  # fmt: skip
    return Obj("monitor", [screen, stand], (a, 0.08), z + c, mount="surface")


def laptop(rng) -> Obj:
    a, b, t = _u(rng, 0.15, 0.18), _u(rng, 0.11, 0.12), 0.01
    shell = _pick(rng, METAL)
    base = Part("laptop base", [Subpart("laptop base", [_box((0, 0, t), (a, b, t))])], shell)
    kb = Part("laptop keyboard", [Subpart("laptop keyboard", [_box((0, 0.02, 2 * t + 0.002), (a - 0.02, b * 0.5, 0.002))])],
              _pick(rng, DARK))  # fmt: skip
    tilt = _u(rng, 0.2, 0.4)  # lean back from vertical
    R = rot_x(tilt)
    hinge = np.array([0, -b, 2 * t])
    c = hinge + R @ np.array([0, -0.004, b])
    screen = Part("laptop screen", [Subpart("laptop screen", [_box(c, (a, 0.004, b), R)])], shell)
    top = c[2] + R[2] @ np.array([0, 0.004, b]) + 0.005
    return Obj("laptop", [base, kb, screen], (a, b + 0.05), float(top), mount="surface")


def cup(rng) -> Obj:
    r, h = _u(rng, 0.035, 0.045), _u(rng, 0.045, 0.06)
    col = _pick(rng, CERAMIC)
    body = Part("cup body", [Subpart("cup body", [_cyl((0, 0, h), r, h, caps=(False, True), solid=True)])], col)
    handle = Part("cup handle", [Subpart("cup handle", [_box((r + 0.012, 0, h), (0.012, 0.006, h * 0.55))])], col)
    return Obj("cup", [body, handle], (r + 0.024, r), 2 * h, mount="surface")


def book(rng, standing=False) -> Obj:
    w, d, h = _u(rng, 0.012, 0.025), _u(rng, 0.07, 0.09), _u(rng, 0.1, 0.13)  # half: thickness, depth, height
    col = _pick(rng, PAPER)
    if standing:
        prim = _box((0, 0, h), (w, d, h), solid=True)
        return Obj("book", [Part("book", [Subpart("book", [prim])], col)], (w, d), 2 * h, mount="surface")
    prim = _box((0, 0, w), (h, d, w), solid=True)
    return Obj("book", [Part("book", [Subpart("book", [prim])], col)], (h, d), 2 * w, mount="surface")


def box_obj(rng, small=False) -> Obj:
    s = _u(rng, 0.08, 0.12) if small else _u(rng, 0.15, 0.25)
    h = s * _u(rng, 0.7, 1.0)
    col = _pick(rng, [(0.72, 0.56, 0.38), (0.65, 0.50, 0.33)])
    body = Part("box body", [Subpart("box body", [_box((0, 0, h * 0.9), (s, s * 0.8, h * 0.9), solid=True)])], col)
    lid = Part("box lid", [Subpart("box lid", [_box((0, 0, h * 1.8 + 0.008), (s + 0.008, s * 0.8 + 0.008, 0.008))])],
               _pick(rng, [(0.62, 0.46, 0.30)]))  # fmt: skip
    return Obj("box", [body, lid], (s + 0.008, s * 0.8 + 0.008), h * 1.8 + 0.016, mount="surface" if small else "floor")


def trash_can(rng) -> Obj:
    r0, r1, h = 0.12, 0.15, _u(rng, 0.17, 0.22)
    body = Part("trash can", [Subpart("trash can", [Prim("frustum", np.array([0, 0, h]), np.eye(3), (r0, r1, h), (True, False))])],
                _pick(rng, METAL + PAINT))  # fmt: skip
    return Obj("trash can", [body], (r1, r1), 2 * h)


def pillow(rng) -> Obj:
    a, b, c = _u(rng, 0.22, 0.28), _u(rng, 0.14, 0.17), _u(rng, 0.05, 0.07)
    prim = Prim("ellipsoid", np.array([0, 0, c]), np.eye(3), (a, b, c), solid=True)
    return Obj("pillow", [Part("pillow", [Subpart("pillow", [prim])], _pick(rng, FABRIC + [(0.95, 0.95, 0.95)]))], (a, b), 2 * c,
               mount="surface")  # fmt: skip


# Wall-mounted objects: local frame x along the wall, y out of the wall (the room side), z up;
# origin on the wall's inner plane at the object's bottom centre.


def picture(rng) -> Obj:
    a, c, f = _u(rng, 0.2, 0.45), _u(rng, 0.15, 0.35), 0.025
    frame_col = _pick(rng, WOOD + METAL)
    bars = [Subpart("frame bar", [_box((0, 0.025, sz * (c - f / 2) + c), (a, 0.025, f / 2))]) for sz in (-1, 1)]
    bars += [Subpart("frame bar", [_box((sx * (a - f / 2), 0.025, c), (f / 2, 0.025, c - f))]) for sx in (-1, 1)]
    canvas = Part("canvas", [Subpart("canvas", [_box((0, 0.016, c), (a - f, 0.006, c - f))])], _pick(rng, PAPER + GREEN))
    return Obj("picture", [Part("picture frame", bars, frame_col), canvas], (a, 0.05), 2 * c, mount="wall")


def clock(rng) -> Obj:
    r = _u(rng, 0.12, 0.17)
    R = rot_x(-np.pi / 2)  # cylinder axis along +y
    face = Part("clock face", [Subpart("clock face", [_cyl((0, 0.02, r), r, 0.02, R=R, solid=True)])], _pick(rng, CERAMIC[:1] + METAL[1:2]))
    hands = [Subpart("clock hand", [_box((0, 0.042, r + r * 0.3), (0.006, 0.002, r * 0.3))]),
             Subpart("clock hand", [_box((r * 0.22, 0.042, r), (r * 0.22, 0.002, 0.006))])]  # fmt: skip
    return Obj("clock", [face, Part("clock hands", hands, _pick(rng, DARK))], (r, 0.044), 2 * r, mount="wall")


def door(rng) -> Obj:
    a, h = _u(rng, 0.4, 0.47), 2.0
    leaf = Part("door leaf", [Subpart("door leaf", [_box((0, 0.009, 0.02 + h / 2), (a, 0.009, h / 2))])], _pick(rng, WOOD + PAINT[:1]))
    handle = Part("door handle", [Subpart("door handle", [_box((a - 0.1, 0.021, 1.0), (0.06, 0.003, 0.012))])], _pick(rng, METAL))
    return Obj("door", [leaf, handle], (a, 0.024), h + 0.02, mount="inwall")


def window(rng) -> Obj:
    a, c, f = _u(rng, 0.4, 0.7), _u(rng, 0.4, 0.6), 0.04
    bars = [Subpart("window frame bar", [_box((0, 0.01, sz * (c - f / 2) + c), (a, 0.01, f / 2))]) for sz in (-1, 1)]
    bars += [Subpart("window frame bar", [_box((sx * (a - f / 2), 0.01, c), (f / 2, 0.01, c - f))]) for sx in (-1, 1)]
    pane = Part("window pane", [Subpart("window pane", [_box((0, 0.004, c), (a - f, 0.002, c - f))])], (0.55, 0.70, 0.85))
    return Obj("window", [Part("window frame", bars, _pick(rng, [(0.95, 0.95, 0.95), (0.3, 0.3, 0.3)])), pane], (a, 0.02), 2 * c,
               mount="inwall")  # fmt: skip


FLOOR_BIG = {"bed": bed, "sofa": sofa, "bookshelf": bookshelf, "cabinet": cabinet,
             "wardrobe": lambda r: cabinet(r, "wardrobe"), "desk": desk, "nightstand": nightstand}  # fmt: skip
FLOOR_SMALL = {"plant": plant, "lamp": lambda r: lamp(r, floor=True), "trash can": trash_can, "box": box_obj}
ON_SURFACE = {"cup": cup, "laptop": laptop, "monitor": monitor, "book": book, "lamp": lamp,
              "plant": lambda r: plant(r, small=True), "box": lambda r: box_obj(r, small=True)}  # fmt: skip
ON_WALL = {"picture": picture, "clock": clock}
IN_WALL = {"door": door, "window": window}

PART_LEVEL_MIN_PARTS = 2
"""Objects with at least this many parts give part-level (LERF) queries."""

CLASSES = sorted({"floor", "wall", "ceiling", "table", "coffee table", "chair", "pillow", "book", *FLOOR_BIG, *FLOOR_SMALL,
                  *ON_SURFACE, *ON_WALL, *IN_WALL})  # fmt: skip
"""Every class the library can generate (all are 3DSSG classes)."""

NYU40 = {"floor": "floor", "wall": "wall", "ceiling": "ceiling", "table": "table", "coffee table": "table", "chair": "chair", "bed": "bed",
         "sofa": "sofa", "bookshelf": "bookshelf", "cabinet": "cabinet", "wardrobe": "otherfurniture",
         "desk": "desk", "nightstand": "night stand", "plant": "otherprop", "lamp": "lamp",
         "trash can": "otherfurniture", "box": "box", "cup": "otherprop", "laptop": "otherprop",
         "monitor": "television", "book": "books", "pillow": "pillow", "picture": "picture",
         "clock": "otherprop", "door": "door", "window": "window"}  # fmt: skip
"""3DSSG class -> NYU40 name (ScanNet's mapping: monitors count as televisions, cups as other props)."""


def library_names() -> tuple[str, ...]:
    """Every class, part and subpart name the library can produce (plus ``object``), sorted.

    Names do not depend on the random draws, so one pass over the builders with a fixed generator
    finds them all.
    """
    rng = np.random.default_rng(0)
    builders = [*FLOOR_BIG.values(), *FLOOR_SMALL.values(), *ON_SURFACE.values(), *ON_WALL.values(), *IN_WALL.values(),
                table, lambda r: table(r, "coffee table"), chair, pillow, lambda r: book(r, standing=True)]  # fmt: skip
    names = {"object", "floor", "ceiling", "wall"}
    for b in builders:
        o = b(rng)
        names |= {o.cls} | {p.name for p in o.parts} | {s.name for p in o.parts for s in p.subparts}
    return tuple(sorted(names))
