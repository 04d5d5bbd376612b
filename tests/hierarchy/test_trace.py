"""How a Gaussian takes its mask label in a view (``hierarchy.trace``): the dominant-pixel trace
against a pixel-loop reference, and a small object in front of a wall whose large splats spread
onto the wall's pixels (the case that merged clocks, pictures and windows into walls)."""

import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from reference.hierarchy_merge import dominant_trace_loop  # noqa: E402

from relags.config import HierarchyConfig  # noqa: E402
from relags.errors import ConfigError  # noqa: E402
from relags.hierarchy import build_hierarchy  # noqa: E402
from relags.hierarchy.views import dominant_trace, trace_views  # noqa: E402
from relags.references.scenes import boxes_scene, langsplat_view, look_at, masks_from_ids, unit  # noqa: E402
from relags.render import rasterize  # noqa: E402
from relags.scene import Camera  # noqa: E402


@pytest.fixture(scope="module")
def wall_and_plate():
    """A 3 × 2 m wall and a 24 cm plate 10 cm in front of it whose splats are twice the wall's size,
    three frontal views and masks drawn from the rendered ids (one per object, all levels)."""
    scene, box, _ = boxes_scene(
        [(0, 0, 0), (0, -0.15, 0)], [(3.0, 0.1, 2.0), (0.24, 0.1, 0.24)], [(0.8, 0.8, 0.8), (0.2, 0.2, 0.9)],
        spacing=0.06, scale=0.03,
    )
    scales = scene.scales.copy()
    scales[box == 1] = 0.06
    scene = replace(scene, scales=scales)
    K = np.array([[60, 0, 40], [0, 60, 30], [0, 0, 1.0]])
    cams = [Camera(look_at((dx, -4.0, 0.3), (0, 0, 0)), K, 80, 60, name=f"v{i}") for i, dx in enumerate((-0.5, 0.0, 0.5))]
    views, ids = [], []
    for cam in cams:
        dom = rasterize(scene, cam, color=False, dominant=True).dominant_id
        m, present = masks_from_ids(dom, box)
        f = unit(np.eye(4)[present])
        views.append(langsplat_view([m, m, m, m], [f, f, f, f], cam.name))
        ids.append(list(present))
    return scene, box, cams, views, ids


def test_dominant_trace_matches_the_pixel_loop(wall_and_plate):
    scene, _, cams, _, _ = wall_and_plate
    rng = np.random.default_rng(0)
    res = rasterize(scene, cams[1], color=False, max_weight=True, dominant=True)
    labels = rng.integers(-1, 5, (2, cams[1].height, cams[1].width)).astype(np.int32)
    codes = unit(rng.normal(size=(5, 7)))
    got, front = dominant_trace(res, labels, codes, scene.n)
    ref, count = dominant_trace_loop(res.dominant_id, res.dominant_weight, labels, codes, scene.n)
    np.testing.assert_allclose(got, ref, rtol=1e-5, atol=1e-6)
    np.testing.assert_array_equal(front, count > 0)
    assert 0 < front.sum() < scene.n  # the hidden ones have no trace


def test_the_summed_trace_gives_the_plate_the_walls_label_and_the_dominant_one_does_not(wall_and_plate):
    scene, box, cams, views, ids = wall_and_plate
    plate = box == 1
    shares, caches = {}, {}
    for mode in ("sum", "dominant"):
        cache = caches[mode] = trace_views(scene, cams, views, HierarchyConfig(trace=mode))
        own = wall = 0.0
        for v in range(len(cams)):
            lab = cache.labels(2, v)
            own += np.mean(lab[plate] == ids[v].index(1)) / len(cams)
            wall += np.mean(lab[plate] == ids[v].index(0)) / len(cams)
        shares[mode] = own, wall
    assert shares["sum"][1] > 0.15, shares  # the paper's trace: a fifth of the plate is "wall"
    assert shares["dominant"][1] == 0.0 and shares["dominant"][0] > 0.1, shares
    # only Gaussians that are seen (dominant somewhere in the view) take a label
    for v, cam in enumerate(cams):
        seen = np.zeros(scene.n, bool)
        d = rasterize(scene, cam, color=False, dominant=True).dominant_id
        seen[d[d >= 0]] = True
        for li in range(3):
            assert not (caches["dominant"].labels(li, v)[~seen] >= 0).any()


def test_the_dominant_trace_keeps_the_plate_apart_from_the_wall_where_the_summed_one_merges_them(wall_and_plate):
    scene, box, cams, views, _ = wall_and_plate
    purity = {}
    for mode in ("dominant", "sum"):
        top = build_hierarchy(scene, cams, views, HierarchyConfig(trace=mode)).labels[2]
        main = np.bincount(top[box == 1]).argmax()
        purity[mode] = np.mean(box[top == main] == 1)
    assert purity["dominant"] > 0.9 and purity["sum"] < 0.6, purity


def test_an_unknown_trace_is_a_config_error(wall_and_plate):
    scene, _, cams, views, _ = wall_and_plate
    with pytest.raises(ConfigError, match="hierarchy.trace"):
        trace_views(scene, cams, views, HierarchyConfig(trace="max"))
