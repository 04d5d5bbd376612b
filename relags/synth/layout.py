"""Room layout: a floor, a ceiling, four walls and 5–25 objects placed without collisions.

World frame: z up, floor at z = 0, the room interior is [0, W] × [0, D] × [0, H]. Objects are put
against walls (furniture backs, doors, windows, pictures), in the middle (a table with chairs
around it) and on other objects' support surfaces (cups on tables, books on shelf boards, pillows
on beds). Placement only decides where things go; which relations hold is computed afterwards
from the placed geometry (:mod:`relags.datasets.relations`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from relags.synth import objects as lib
from relags.synth.objects import Obj, Part, Subpart
from relags.synth.prims import Prim

OCCLUDERS = {"bed", "sofa", "cabinet", "wardrobe", "nightstand", "bookshelf", "box", "trash can",
             "door", "window", "picture", "clock"}  # fmt: skip
"""Classes whose back/bottom hides the wall or floor behind them (no splats are put there)."""


@dataclass(frozen=True)
class Wall:
    """A wall: inner plane through ``start`` with inward normal ``n``; ``e`` runs along it for ``length``."""

    start: np.ndarray
    e: np.ndarray
    n: np.ndarray
    length: float

    @property
    def yaw(self) -> float:
        """Yaw mapping an object's local +y (its front) onto ``n``."""
        return float(np.arctan2(-self.n[0], self.n[1]))


@dataclass(eq=False)
class Room:
    """The room: size, walls and placed objects (ids are list positions + 1)."""

    size: tuple[float, float, float]
    walls: list[Wall]
    objects: list[Obj] = field(default_factory=list)
    wall_of: dict[int, int] = field(default_factory=dict)  # object index -> wall index (wall-mounted, against-wall)


def _rect_corners(c, yaw, half) -> np.ndarray:
    ca, sa = np.cos(yaw), np.sin(yaw)
    ex, ey = np.array([ca, sa]) * half[0], np.array([-sa, ca]) * half[1]
    return np.array([c + ex + ey, c - ex + ey, c - ex - ey, c + ex - ey])


def rects_overlap(r1, r2, margin: float = 0.0) -> bool:
    """Separating-axis test of two rotated rectangles (centre (2,), yaw, half (2,))."""
    c1, c2 = _rect_corners(*r1), _rect_corners(*r2)
    for yaw in (r1[1], r2[1]):
        for ax in (np.array([np.cos(yaw), np.sin(yaw)]), np.array([-np.sin(yaw), np.cos(yaw)])):
            p1, p2 = c1 @ ax, c2 @ ax
            if p1.max() + margin <= p2.min() or p2.max() + margin <= p1.min():
                return False
    return True


def rect_inside(inner, outer, margin: float = 0.0) -> bool:
    """All corners of ``inner`` lie inside ``outer`` shrunk by ``margin``."""
    c = _rect_corners(*inner) - outer[0]
    ca, sa = np.cos(outer[1]), np.sin(outer[1])
    loc = c @ np.array([[ca, -sa], [sa, ca]])
    return bool(np.all(np.abs(loc[:, 0]) <= outer[2][0] - margin) and np.all(np.abs(loc[:, 1]) <= outer[2][1] - margin))


def shell(rng: np.random.Generator, size) -> tuple[list[Obj], list[Wall]]:
    """Floor, ceiling and four walls as objects (slabs 0.1 m thick outside the interior)."""
    W, D, H = size
    t = 0.1
    floor_col, wall_col = lib._pick(rng, lib.SHELL_COLORS["floor"]), lib._pick(rng, lib.SHELL_COLORS["wall"])

    def slab(cls, c, half, col):
        p = Prim("box", np.asarray(c, float), np.eye(3), tuple(half))
        return Obj(cls, [Part(cls, [Subpart(cls, [p])], col)], (half[0], half[1]), 2 * half[2], mount="shell")

    objs = [slab("floor", (W / 2, D / 2, -t / 2), (W / 2 + t, D / 2 + t, t / 2), floor_col),
            slab("ceiling", (W / 2, D / 2, H + t / 2), (W / 2 + t, D / 2 + t, t / 2), (0.93, 0.93, 0.92))]  # fmt: skip
    walls = [Wall(np.array([0, 0.0]), np.array([1.0, 0]), np.array([0, 1.0]), W),
             Wall(np.array([W, 0.0]), np.array([0, 1.0]), np.array([-1.0, 0]), D),
             Wall(np.array([W, D]), np.array([-1.0, 0]), np.array([0, -1.0]), W),
             Wall(np.array([0, D]), np.array([0, -1.0]), np.array([1.0, 0]), D)]  # fmt: skip
    for w in walls:
        mid = w.start + w.e * w.length / 2 - w.n * t / 2
        half = np.abs(w.e) * (w.length / 2 + t) + np.abs(w.n) * t / 2
        objs.append(slab("wall", (mid[0], mid[1], H / 2), (half[0], half[1], H / 2), wall_col))
    return objs, walls


class Placer:
    """Greedy collision-free placement of objects on the floor, on walls and on supports."""

    def __init__(self, rng: np.random.Generator, room: Room):
        self.rng, self.room = rng, room
        self.floor: list[tuple] = []  # footprints (centre, yaw, half, height)
        self.wall_items: list[tuple] = []  # (wall, s0, s1, z0, z1)
        self.items: dict[int, list[tuple]] = {}  # support key -> footprints
        self.keepout: list[tuple] = []

    def _free(self, rect) -> bool:
        W, D, _ = self.room.size
        corners = _rect_corners(*rect)
        if corners[:, 0].min() < -1e-6 or corners[:, 1].min() < -1e-6 or corners[:, 0].max() > W + 1e-6 or corners[:, 1].max() > D + 1e-6:
            return False
        if any(rects_overlap(rect, k, 0.0) for k in self.keepout):
            return False
        return not any(rects_overlap(rect, f[:3], 0.03) for f in self.floor)

    def add(self, obj: Obj, yaw: float, pos, wall: int | None = None) -> int:
        placed = obj.placed(yaw, np.asarray(pos, float))
        self.room.objects.append(placed)
        idx = len(self.room.objects) - 1
        if wall is not None:
            self.room.wall_of[idx] = wall
        if obj.mount == "floor":
            self.floor.append((np.asarray(pos[:2], float), yaw, obj.footprint, obj.height))
        return idx

    def against_wall(self, obj: Obj, tries: int = 40) -> int | None:
        for _ in range(tries):
            wi = int(self.rng.integers(4))
            w = self.room.walls[wi]
            a, b = obj.footprint
            if w.length < 2 * a + 0.1:
                continue
            s = self.rng.uniform(a, w.length - a)
            gap = 0.0 if self.rng.random() < 0.7 else self.rng.uniform(0.05, 0.12)
            c = w.start + w.e * s + w.n * (b + gap)
            if self._free((c, w.yaw, (a, b))):
                return self.add(obj, w.yaw, (c[0], c[1], 0.0), wall=wi)
        return None

    def free_floor(self, obj: Obj, yaw=None, center=None, spread=None, tries: int = 40) -> int | None:
        W, D, _ = self.room.size
        for _ in range(tries):
            y = float(self.rng.uniform(0, 2 * np.pi)) if yaw is None else yaw
            if center is None:
                c = self.rng.uniform([0.3, 0.3], [W - 0.3, D - 0.3])
            else:
                c = np.asarray(center) + self.rng.uniform(-spread, spread, 2)
            if self._free((c, y, obj.footprint)):
                return self.add(obj, y, (c[0], c[1], 0.0))
        return None

    def on_wall(self, obj: Obj, z_range, tries: int = 40) -> int | None:
        H = self.room.size[2]
        for _ in range(tries):
            wi = int(self.rng.integers(4))
            w = self.room.walls[wi]
            a = obj.footprint[0]
            if w.length < 2 * a + 0.4:
                continue
            s = self.rng.uniform(a + 0.15, w.length - a - 0.15)
            z0 = 0.0 if obj.cls == "door" else self.rng.uniform(*z_range)
            z1 = z0 + obj.height
            if z1 > H - 0.05:
                continue
            if any(wj == wi and s - a < t1 + 0.1 and t0 - 0.1 < s + a and z0 < u1 + 0.1 and u0 - 0.1 < z1
                   for wj, t0, t1, u0, u1 in self.wall_items):  # fmt: skip
                continue
            front = (w.start + w.e * s + w.n * 0.35, w.yaw, (a + 0.05, 0.35))
            if any(rects_overlap(front, f[:3]) and f[3] > z0 - 0.1 for f in self.floor):
                continue
            c = w.start + w.e * s
            self.wall_items.append((wi, s - a, s + a, z0, z1))
            if obj.cls == "door":
                self.keepout.append((w.start + w.e * s + w.n * 0.45, w.yaw, (a + 0.1, 0.45)))
            return self.add(obj, w.yaw, (c[0], c[1], z0), wall=wi)
        return None

    def on_support(self, obj: Obj, sup_obj: int, kinds=("top", "shelf"), tries: int = 30) -> int | None:
        host = self.room.objects[sup_obj]
        sups = [(j, s) for j, s in enumerate(host.supports) if s.kind in kinds and s.clearance >= obj.height + 0.01]
        if not sups:
            return None
        for _ in range(tries):
            j, s = sups[int(self.rng.integers(len(sups)))]
            if s.kind == "shelf":
                yaw = s.yaw
            else:
                yaw = s.yaw + float(self.rng.choice([0, np.pi / 2, np.pi, -np.pi / 2])) + self.rng.uniform(-0.3, 0.3)
            ca, sa = np.cos(s.yaw), np.sin(s.yaw)
            off = self.rng.uniform(-1, 1, 2) * np.asarray(s.half)
            c = s.center[:2] + np.array([ca * off[0] - sa * off[1], sa * off[0] + ca * off[1]])
            rect = (c, yaw, obj.footprint)
            if not rect_inside(rect, (s.center[:2], s.yaw, s.half), 0.01):
                continue
            key = (sup_obj, j)
            if any(rects_overlap(rect, r, 0.015) for r in self.items.get(key, [])):
                continue
            self.items.setdefault(key, []).append(rect)
            return self.add(obj, yaw, (c[0], c[1], s.center[2]))
        return None


def layout_room(rng: np.random.Generator, n_objects: tuple[int, int]) -> Room:
    """A furnished room with between ``n_objects[0]`` and ``n_objects[1]`` objects (shell excluded).

    Args:
        rng: the scene's generator.
        n_objects: (min, max) number of objects besides floor, ceiling and walls.
    """
    size = (float(rng.uniform(4.0, 6.0)), float(rng.uniform(3.6, 5.5)), float(rng.uniform(2.5, 2.9)))
    objs, walls = shell(rng, size)
    room = Room(size, walls, objs)
    pl = Placer(rng, room)
    n_shell = len(objs)
    target = int(rng.integers(n_objects[0], n_objects[1] + 1))

    def count():
        return len(room.objects) - n_shell

    if rng.random() < 0.7:
        pl.on_wall(lib.door(rng), (0, 0))
    for _ in range(int(rng.integers(0, 3))):
        pl.on_wall(lib.window(rng), (0.8, 1.2))
    hosts = _central_group(rng, pl, str(rng.choice(["dining", "desk", "lounge"], p=[0.5, 0.3, 0.2])))
    big = ["bookshelf", "cabinet", "wardrobe", "bed", "nightstand", "bookshelf", "cabinet"]
    for name in rng.permutation(big)[: int(rng.integers(1, 4))]:
        if count() >= target:
            break
        i = pl.against_wall(lib.FLOOR_BIG[name](rng))
        if i is not None and name in ("bookshelf", "cabinet", "nightstand", "bed"):
            hosts.append(i)
    for name in rng.permutation(sorted(lib.FLOOR_SMALL))[: int(rng.integers(0, 3))]:
        if count() < target:
            pl.free_floor(lib.FLOOR_SMALL[name](rng))
    for _ in range(int(rng.integers(1, 3))):
        pl.on_wall(lib.picture(rng), (1.2, 1.6))
    if rng.random() < 0.4:
        pl.on_wall(lib.clock(rng), (1.7, 2.0))
    _fill_supports(rng, pl, hosts, lambda: count() < target)
    _ensure_duplicate(rng, pl, hosts, n_shell)
    return room


def _central_group(rng, pl: Placer, group: str) -> list[int]:
    """A desk with a chair, a sofa with a coffee table, or (also as fallback) a table with 2–4 chairs.

    Returns:
        Indices of the objects that offer support surfaces.
    """
    room, hosts = pl.room, []
    W, D, _ = room.size
    if group == "desk":
        t = pl.against_wall(lib.desk(rng))
        if t is not None:
            hosts.append(t)
            d = room.objects[t]
            fwd = np.array([-np.sin(d.yaw), np.cos(d.yaw)])
            pl.free_floor(lib.chair(rng), yaw=d.yaw + np.pi, center=d.position[:2] + fwd * (d.footprint[1] + 0.35), spread=0.15)
    if group == "lounge":
        s = pl.against_wall(lib.sofa(rng))
        if s is not None:
            so = room.objects[s]
            fwd = np.array([-np.sin(so.yaw), np.cos(so.yaw)])
            c = so.position[:2] + fwd * (so.footprint[1] + 0.55)
            t = pl.free_floor(lib.table(rng, "coffee table"), yaw=so.yaw, center=c, spread=0.1)
            if t is not None:
                hosts.append(t)
    if group == "dining" or not hosts:
        yaw = float(rng.choice([0, np.pi / 2])) + rng.uniform(-0.2, 0.2)
        t = pl.free_floor(lib.table(rng), yaw=yaw, center=(W / 2, D / 2), spread=0.5)
        if t is not None:
            hosts.append(t)
            tb = room.objects[t]
            tmpl = lib.chair(rng)  # one template: the chairs are identical ("same as")
            for k in rng.permutation(4)[: int(rng.integers(2, 5))]:
                ang = tb.yaw + k * np.pi / 2
                half = tb.footprint[0] if k % 2 == 1 else tb.footprint[1]
                d = np.array([-np.sin(ang), np.cos(ang)])  # towards side k
                c = tb.position[:2] + d * (half + tmpl.footprint[1] + rng.uniform(0.05, 0.2))
                pl.free_floor(tmpl, yaw=ang + np.pi, center=c, spread=0.02, tries=5)
    return hosts


def _fill_supports(rng, pl: Placer, hosts: list[int], more) -> None:
    """Put small things on the hosts' surfaces while ``more()``: pillows on beds, books/boxes in shelves, the rest on tops."""
    small = sorted(lib.ON_SURFACE)
    for _ in range(60):
        if not (more() and hosts):
            return
        h = hosts[int(rng.integers(len(hosts)))]
        host = pl.room.objects[h]
        if host.cls == "bed":
            pl.on_support(lib.pillow(rng), h, kinds=("bed",))
            continue
        name = small[int(rng.integers(len(small)))]
        if any(s.kind == "shelf" for s in host.supports) and rng.random() < 0.7:
            obj = lib.book(rng, standing=True) if rng.random() < 0.75 else lib.box_obj(rng, small=True)
            pl.on_support(obj, h, kinds=("shelf",))
            continue
        pl.on_support(lib.ON_SURFACE[name](rng), h, kinds=("top",))


def _ensure_duplicate(rng, pl: Placer, hosts: list[int], n_shell: int) -> None:
    """Make sure some class occurs twice (triplet queries need two instances of one class)."""
    classes = [o.cls for o in pl.room.objects[n_shell:] if o.cls not in ("door", "window")]
    if len(classes) != len(set(classes)):
        return
    for _ in range(20):
        for h in hosts:
            if pl.on_support(lib.cup(rng), h, kinds=("top", "shelf")) is not None:
                if pl.on_support(lib.cup(rng), h, kinds=("top", "shelf")) is not None:
                    return
    pl.free_floor(lib.box_obj(rng))
    pl.free_floor(lib.box_obj(rng))
