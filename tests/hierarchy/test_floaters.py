"""Floaters (translucent, labelled in no view) leave the clusters of what they float near
(``hierarchy.floater_opacity``): random nested levels against the loop reference, and a clump of
floaters in front of a plate."""

import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from reference.hierarchy_floaters import separate_floaters_loop  # noqa: E402

from relags.config import HierarchyConfig  # noqa: E402
from relags.hierarchy import build_hierarchy  # noqa: E402
from relags.hierarchy.blind import labelled_anywhere  # noqa: E402
from relags.hierarchy.floaters import floater_mask, separate_floaters  # noqa: E402
from relags.references.scenes import SH_C0, boxes_scene, langsplat_view, look_at, masks_from_ids, unit  # noqa: E402
from relags.render import rasterize  # noqa: E402
from relags.scene import Camera  # noqa: E402


def _nested(rng, n, sizes):
    levels, lab = [], rng.integers(0, sizes[0], n)
    for m in sizes[1:]:
        levels.append(np.unique(lab, return_inverse=True)[1])
        up = rng.integers(0, m, int(lab.max()) + 1)
        lab = up[lab]
    levels.append(np.unique(lab, return_inverse=True)[1])
    return levels


@pytest.mark.parametrize("seed", range(6))
def test_separate_floaters_matches_the_loop_reference_and_nests(seed):
    rng = np.random.default_rng(seed)
    n = 300
    levels = _nested(rng, n, (60, 20, 6))
    op = np.where(rng.random(n) < 0.3, rng.uniform(0.001, 0.2, n), rng.uniform(0.5, 1.0, n))
    idx = [[np.sort(rng.choice(n, rng.integers(0, 120), replace=False)).astype(np.int32) for _ in range(4)] for _ in range(3)]
    seen = labelled_anywhere(n, [i for per_level in idx for i in per_level])
    got = separate_floaters(levels, floater_mask(op, seen, 0.1))
    want = separate_floaters_loop(levels, op, idx, 0.1)
    fl = floater_mask(op, seen, 0.1)
    assert fl.any() and (~fl).any()
    for g, w, lab in zip(got, want, levels):
        np.testing.assert_array_equal(g, w)
        assert set(np.unique(g)) == set(range(int(g.max()) + 1))  # contiguous
        for c in np.unique(g):  # a cluster holds floaters only or none
            assert len(set(fl[g == c])) == 1
            assert len(set(lab[g == c])) == 1  # and lies in one original cluster
    for lo, hi in zip(got[:-1], got[1:]):  # nesting: one parent per cluster
        for c in np.unique(lo):
            assert np.unique(hi[lo == c]).size == 1


def test_a_cluster_of_floaters_only_and_opaque_unlabelled_gaussians_stay_as_they_are():
    levels = [np.array([0, 0, 1, 1, 2, 2]), np.array([0, 0, 0, 0, 1, 1])]
    op = np.array([0.9, 0.9, 0.05, 0.02, 0.9, 0.05])
    seen = np.array([1, 0, 0, 0, 1, 1], bool)  # Gaussian 1 is opaque and unlabelled: not a floater
    fl = floater_mask(op, seen, 0.1)
    np.testing.assert_array_equal(fl, [0, 0, 1, 1, 0, 0])
    got = separate_floaters(levels, fl)
    np.testing.assert_array_equal(got[0], [0, 0, 1, 1, 2, 2])  # cluster 1 was floaters only
    np.testing.assert_array_equal(got[1], [0, 0, 1, 1, 2, 2])  # level 2's cluster 0 loses them to a companion
    assert all(np.array_equal(g, lab) for g, lab in zip(separate_floaters(levels, np.zeros(6, bool)), levels))


@pytest.fixture(scope="module")
def floaters_before_plate():
    """A 3 × 2 m wall, a 40 × 10 × 40 cm plate 10 cm in front of it, and 60 floaters of the plate's
    blue at opacity 0.01–0.05 in a 30 cm cube 15–45 cm in front of the plate, three frontal views,
    masks from the rendered ids (one per object; the floaters are never the ones seen)."""
    scene, box, _ = boxes_scene(
        [(0, 0, 0), (0, -0.2, 0)], [(3.0, 0.1, 2.0), (0.4, 0.1, 0.4)], [(0.8, 0.8, 0.8), (0.2, 0.2, 0.9)],
        spacing=0.06, scale=0.03,
    )
    rng = np.random.default_rng(0)
    k = 60
    pos = np.column_stack([rng.uniform(-0.15, 0.15, k), rng.uniform(-0.7, -0.4, k), rng.uniform(-0.15, 0.15, k)])
    pick = np.flatnonzero(box == 1)[:k]
    extra = scene.subset(pick)
    extra = replace(extra, means=pos.astype(np.float32), opacities=rng.uniform(0.01, 0.05, k).astype(np.float32))
    cat = {f: np.concatenate([getattr(scene, f), getattr(extra, f)]) for f in ("means", "scales", "quats", "opacities", "sh")}
    scene = replace(scene, **cat)
    box = np.concatenate([box, np.full(k, -1)])
    K = np.array([[60, 0, 40], [0, 60, 30], [0, 0, 1.0]])
    cams = [Camera(look_at((dx, -4.0, 0.0), (0, 0, 0)), K, 80, 60, name=f"v{i}") for i, dx in enumerate((-0.3, 0.0, 0.3))]
    views = []
    for cam in cams:
        m, present = masks_from_ids(rasterize(scene, cam, color=False, dominant=True).dominant_id, np.maximum(box, 0))
        f = unit(np.eye(4)[present])
        views.append(langsplat_view([m, m, m, m], [f, f, f, f], cam.name))
    return scene, box, cams, views


def test_floaters_in_front_of_a_plate_leave_its_clusters(floaters_before_plate):
    scene, box, cams, views = floaters_before_plate
    plate, fl = box == 1, box == -1
    got = {}
    for t in (0.0, HierarchyConfig().floater_opacity):
        h = build_hierarchy(scene, cams, views, HierarchyConfig(floater_opacity=t))
        seen = labelled_anywhere(scene.n, [i for per_level in h.view_labels.idx for i in per_level])
        assert not seen[fl].any()  # no view labels a floater
        got[t] = [np.isin(lab, np.unique(lab[plate])) for lab in h.labels]  # the plate's clusters, per level
    assert any(g[fl].any() for g in got[0.0]), "off: some floaters share a cluster with the plate"
    for g, g0 in zip(got[HierarchyConfig().floater_opacity], got[0.0]):
        assert not g[fl].any()  # on: none at any level
        np.testing.assert_array_equal(g[~fl], g0[~fl])  # and nothing else changes
