"""Maximum Weight Pruning: strict threshold, original indices, disabled = keep all."""

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent / "render"))
from _render_scenes import camera, random_scene  # noqa: E402

from relags.config import PruneConfig  # noqa: E402
from relags.prune import prune_gaussians  # noqa: E402
from relags.scene import GaussianScene  # noqa: E402


def _scene_with_planted_hidden_and_faint():
    base = random_scene(30, "3dgs", 0, seed=3, spread=0.6)
    means, opac = base.means.copy(), base.opacities.copy()
    means[5] = [0.0, 0.0, -10.0]  # behind the camera: never seen
    means[9] = [40.0, 0.0, 0.0]  # far outside every view
    opac[12] = 1e-3  # below 1/255: never blended
    return GaussianScene(means, base.scales, base.quats, opac, base.sh)


def test_pruning_keeps_original_ids_of_gaussians_above_the_threshold():
    scene = _scene_with_planted_hidden_and_faint()
    cams = [camera(), camera(eye=(4.0, 0.0, 0.0))]
    res = prune_gaussians(scene, cams, PruneConfig(tau_contrib=5e-4))
    assert res.kept.dtype == np.int64 and np.all(np.diff(res.kept) > 0)
    assert not np.isin([5, 9, 12], res.kept).any()
    assert res.max_weight[[5, 9, 12]].tolist() == [0.0, 0.0, 0.0]
    assert np.array_equal(res.kept, np.flatnonzero(res.max_weight > 5e-4))


def test_the_threshold_is_strict():
    scene = _scene_with_planted_hidden_and_faint()
    cams = [camera()]
    w = prune_gaussians(scene, cams, PruneConfig(tau_contrib=0.0)).max_weight
    tau = float(np.sort(w[w > 0])[3])  # exactly the 4th smallest positive weight
    kept = prune_gaussians(scene, cams, PruneConfig(tau_contrib=tau)).kept
    assert tau == w[kept].min() or tau not in w[kept]
    assert np.array_equal(kept, np.flatnonzero(w > tau)) and kept.size == (w > 0).sum() - 4


def test_disabled_pruning_keeps_every_gaussian():
    scene = _scene_with_planted_hidden_and_faint()
    res = prune_gaussians(scene, [camera()], PruneConfig(enabled=False))
    assert np.array_equal(res.kept, np.arange(scene.n))
    assert res.max_weight.shape == (scene.n,) and res.max_weight[5] == 0
