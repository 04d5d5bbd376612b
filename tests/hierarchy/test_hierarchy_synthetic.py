"""The hierarchy on the embedded synthetic dataset: level 3 recovers the ground-truth objects,
level 2 their parts (mean best-match IoU over surface Gaussians; pruned ones count as misses)."""

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from reference.hierarchy_merge import best_match_iou_loop  # noqa: E402

from relags.config import HierarchyConfig, LiftConfig, PruneConfig  # noqa: E402
from relags.hierarchy import build_hierarchy  # noqa: E402
from relags.hierarchy.quality import best_match_iou  # noqa: E402
from relags.lift import aggregate_features  # noqa: E402


def _run(root: Path):
    from relags.io import read_cameras, read_gaussians, read_language_features
    from relags.prune import prune_gaussians

    d = root / "scene_000"
    scene = read_gaussians(d / "model" / "point_cloud" / "iteration_30000" / "point_cloud.ply")
    cams = read_cameras(d / "model" / "cameras.json")
    views = read_language_features(d / "source" / "language_features", [c.name for c in cams])
    keep = prune_gaussians(scene, cams, PruneConfig()).kept
    h = build_hierarchy(scene, cams, views, HierarchyConfig(), keep=keep)
    lift = aggregate_features(scene, cams, views, h, LiftConfig())
    inst = np.load(d / "gt" / "instances.npy")
    parts = np.load(d / "gt" / "parts.npy")
    return scene, h, lift, inst, parts


def _generate(tmp_path_factory, size):
    from relags.synth.synthetic import generate_dataset

    return generate_dataset(tmp_path_factory.mktemp(f"synth_{size}"), 1, size, 0)


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):  # about 30 s alone (generation + pipeline), more on a loaded machine
    return _run(_generate(tmp_path_factory, "tiny"))


def test_best_match_iou_matches_the_loop_reference():
    rng = np.random.default_rng(0)
    gt = rng.integers(-1, 6, 400)
    pred = np.where(rng.random(400) < 0.7, gt, rng.integers(-1, 9, 400))
    np.testing.assert_allclose(best_match_iou(gt, pred), best_match_iou_loop(gt, pred), rtol=1e-12)


@pytest.mark.slow
def test_tiny_synthetic_scene_gives_a_valid_hierarchy_whose_top_level_finds_the_objects(tiny):
    scene, h, lift, inst, parts = tiny
    kept = h.labels[0] >= 0
    assert (h.labels[:, kept] >= 0).all() and (h.labels[:, ~kept] == -1).all()
    assert h.sizes[0].size > h.sizes[1].size > h.sizes[2].size
    # 8 views of 160x120 px: small objects and parts get few mask pixels, so this checks validity
    # more than quality (measured: objects 0.47 at level 3, parts 0.36 at level 2; floaters in a
    # cluster count against it). The quality bar is on `small` below.
    objects = best_match_iou(inst, h.labels[2]).mean()
    assert objects > 0.4
    p2, p3 = best_match_iou(parts, h.labels[1]).mean(), best_match_iou(parts, h.labels[2]).mean()
    assert p2 > 0.3 and p2 > p3
    # Clusters seen in some view carry unit features. Under hierarchy.trace=dominant a fragment no
    # view shows in front (a box's underside) takes no label and stays featureless: many small
    # clusters (55 % of them seen here), few Gaussians (measured 2-4 % unseen on small rooms).
    seen = lift.n_views[2] > 0
    assert seen[h.labels[2][kept]].mean() > 0.9
    np.testing.assert_allclose(np.linalg.norm(lift.features[2][seen], axis=1), 1, atol=1e-5)


@pytest.mark.slow
def test_small_synthetic_scene_recovers_objects_at_level_three_and_parts_at_level_two(tmp_path_factory):
    scene, h, lift, inst, parts = _run(_generate(tmp_path_factory, "small"))
    assert best_match_iou(inst, h.labels[2]).mean() > 0.8  # measured 0.88
    assert best_match_iou(parts, h.labels[1]).mean() > 0.6  # measured 0.66
