"""Pieces of the synthetic generator on planted inputs: primitives, relations, masks, polygons, vocab."""

from __future__ import annotations

import numpy as np
import pytest
from reference.synthetic import majority_loop, prim_boundary_points, quat_to_matrix, rasterize_polygon_loop

from relags.synth import objects as lib
from relags.datasets import vocab
from relags.synth.gaussians import mat_to_quat
from relags.synth.gt import mask_polygons
from relags.synth.layout import Room, shell
from relags.synth.masks import MaskDefects, majority, make_masks, merge, miss, split
from relags.synth.prims import Prim, rot_x, rot_z, sample_surface
from relags.synth.relations import derive_relations, object_geometry


def test_vocabularies_are_the_published_lists(vocab_dir):
    assert vocab.predicates() == tuple((vocab_dir / "3dssg_predicates.txt").read_text().split("\n")[:27])
    assert len(vocab.classes160()) == 160 and vocab.nyu40().id_of("chair") == 5
    assert len(vocab.nyu40().subsets["in19"]) == 19 and len(vocab.nyu40().subsets["in10"]) == 10
    assert set(lib.CLASSES) <= set(vocab.classes160())


@pytest.mark.parametrize("shape,size", [("box", (0.3, 0.1, 0.2)), ("cylinder", (0.1, 0.3)), ("frustum", (0.2, 0.1, 0.15)),
                                        ("ellipsoid", (0.3, 0.1, 0.2))])  # fmt: skip
def test_primitive_samples_lie_on_the_surface_and_extents_match_dense_points(shape, size):
    R = rot_z(0.4) @ rot_x(0.3)
    p = Prim(shape, np.array([1.0, 2.0, 0.5]), R, size)
    s = sample_surface(p, 0.02, np.random.default_rng(0))
    assert len(s.points) > 50
    inside = p.contains(s.points, margin=-1e-3)
    strictly = p.contains(s.points, margin=1e-3)
    assert inside.all() and not strictly.any()
    np.testing.assert_allclose(np.linalg.norm(s.normals, axis=1), 1.0, rtol=0, atol=1e-9)
    np.testing.assert_allclose((s.normals * s.tangents).sum(1), 0.0, rtol=0, atol=1e-9)
    ref = prim_boundary_points(p.to_json(), n=720 if shape != "ellipsoid" else 360)
    lo, hi = p.bounds()
    np.testing.assert_allclose(lo, ref.min(0), rtol=0, atol=2e-3)
    np.testing.assert_allclose(hi, ref.max(0), rtol=0, atol=2e-3)


def test_mat_to_quat_inverts_the_written_out_rotation():
    rng = np.random.default_rng(0)
    q = rng.normal(size=(200, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    q *= np.sign(q[:, :1])
    R = np.stack([quat_to_matrix(x) for x in q])
    np.testing.assert_allclose(mat_to_quat(R), q, rtol=0, atol=1e-9)


def _planted_room() -> Room:
    """A 4 × 4 room: a table with a cup on it, a chair, a bookshelf with a book inside, a picture."""
    rng = np.random.default_rng(0)
    objs, walls = shell(rng, (4.0, 4.0, 2.6))
    room = Room((4.0, 4.0, 2.6), walls, objs)
    table = lib.table(rng).placed(0.0, np.array([2.0, 2.0, 0.0]))
    top = table.supports[0].center[2]
    cup = lib.cup(rng).placed(0.0, np.array([2.1, 2.0, top]))
    chair = lib.chair(rng).placed(np.pi, np.array([2.0, 3.0, 0.0]))
    shelf = lib.bookshelf(rng).placed(walls[0].yaw, np.array([0.8, lib.bookshelf(np.random.default_rng(0)).footprint[1], 0.0]))
    shelf_sup = shelf.supports[0]
    book = lib.book(rng, standing=True).placed(shelf_sup.yaw, np.array([0.8, shelf_sup.center[1], shelf_sup.center[2]]))
    pic = lib.picture(rng).placed(walls[2].yaw, np.array([2.0, 4.0, 1.4]))
    room.objects += [table, cup, chair, shelf, book, pic]
    return room


def test_relations_of_a_planted_room_are_derived_from_its_geometry():
    room = _planted_room()
    ids = {o.cls: i + 1 for i, o in enumerate(room.objects)}
    walls = [i + 1 for i, o in enumerate(room.objects) if o.cls == "wall"]
    V = np.eye(4)
    V[:3, :3] = np.array([[1.0, 0, 0], [0, 0, -1.0], [0, 1.0, 0]])  # looks along +y, right = +x
    rels = set(derive_relations(room, object_geometry(room), V))
    t, c, ch, sh, b, p = (ids[k] for k in ("table", "cup", "chair", "bookshelf", "book", "picture"))
    floor = ids["floor"]
    expected = {(t, floor, "standing on"), (t, floor, "supported by"), (c, t, "standing on"), (c, t, "supported by"),
                (ch, floor, "standing on"), (sh, floor, "standing on"), (b, sh, "inside"), (b, sh, "standing on"),
                (p, walls[2], "hanging on"), (sh, walls[0], "attached to"), (t, c, "bigger than"), (c, t, "smaller than")}  # fmt: skip
    assert expected <= rels
    assert (c, floor, "standing on") not in rels and (p, floor, "supported by") not in rels
    assert (c, t, "inside") not in rels and (ch, t, "inside") not in rels
    assert (t, ch, "front") in rels and (ch, t, "behind") in rels  # the chair is farther along +y


def test_majority_matches_the_loop_reference():
    rng = np.random.default_rng(1)
    lab = rng.integers(-1, 6, (30, 40))
    gt = rng.integers(-1, 9, (30, 40))
    assert majority(lab, 6, gt).tolist() == majority_loop(lab, 6, gt)


def test_split_merge_and_miss_do_what_they_say():
    rng = np.random.default_rng(0)
    lab = np.full((40, 60), -1)
    lab[:, :30], lab[:, 30:58], lab[0:2, 58:] = 0, 1, 2
    s, n = split(lab, 3, rng, prob=1.0)
    assert n == 5  # masks 0 and 1 are cut in two, the 4-pixel mask 2 is too small to split
    assert all(len(np.unique(s[lab == k])) == (2 if k < 2 else 1) for k in range(3))
    m, n = merge(lab, 3, rng, prob=1.0)
    assert n == 1 and np.array_equal(m >= 0, lab >= 0)
    m, n = merge(lab, 3, rng, prob=1.0, parent=np.where(lab == 0, 0, 1))  # 0 and 1 lie in different parents
    assert n == 2
    d = MaskDefects(miss_area=0.01, miss_prob=1.0)
    m, n = miss(lab, 3, rng, d)
    assert n == 2 and np.all(m[lab == 2] == -1)


def test_make_masks_nests_levels_and_names_each_mask():
    ids = np.full((3, 60, 80), -1)
    ids[0, :, :40], ids[0, :, 40:] = 1, 2
    ids[1, :, :40], ids[1, :30, 40:], ids[1, 30:, 40:] = 0, 1, 2
    ids[2] = ids[1] + 10 * (np.arange(80)[None] > 60)
    names = {"object": {1: "wall", 2: "table"}, "part": {0: "wall", 1: "table top", 2: "table legs"},
             "subpart": {0: "wall", 1: "table top", 2: "table leg", 11: "table top", 12: "table leg"},
             "part_object": {0: 1, 1: 2, 2: 2}, "subpart_part": {0: 0, 1: 1, 2: 2, 11: 1, 12: 2}}  # fmt: skip
    vm = make_masks(ids, names, np.random.default_rng(0), MaskDefects(split_prob=0.0, merge_prob=0.0))
    D, S, M, L = vm.maps
    assert vm.counts[3] == 2 and sorted(vm.texts[3]) == ["table", "wall"]
    assert sorted(vm.texts[2]) == ["table legs", "table top", "wall"]
    for child, parent in ((S, M), (M, L), (D, L)):
        for k in np.unique(child[child >= 0]):
            assert len(np.unique(parent[child == k])) == 1


def test_polygons_reproduce_the_mask_they_outline():
    yy, xx = np.mgrid[:50, :70]
    mask = ((xx - 20) ** 2 + (yy - 25) ** 2 < 15**2) | ((xx > 45) & (xx < 65) & (yy > 5) & (yy < 20))
    mask[20:30, 15:25] = False  # a hole: only outer boundaries are kept
    polys = mask_polygons(mask)
    assert len(polys) == 2
    filled = np.zeros_like(mask)
    for p in polys:
        filled |= rasterize_polygon_loop(p, 50, 70)
    outer = mask.copy()
    outer[20:30, 15:25] = True
    inter, union = (filled & outer).sum(), (filled | outer).sum()
    assert inter / union > 0.97


def test_every_size_shows_the_same_room_with_its_own_density():
    from relags.synth.synthetic import SynthConfig, build_scene

    a, b = build_scene(7, 2, SynthConfig(size="tiny")), build_scene(7, 2, SynthConfig(size="small"))
    assert a.classes == b.classes and a.rels == b.rels and a.room.size == b.room.size
    assert 3000 < a.scene.n < 6000 and 25000 < b.scene.n < 40000
    assert len(a.cams) == 8 and len(b.cams) == 24 and (b.cams[0].width, b.cams[0].height) == (320, 240)
