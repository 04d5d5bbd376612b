"""Language lifting (§4): view features and ROFA against the loop references in tests/reference/rofa.py,
planted outlier views, and the end-to-end lift on the planted two-box scene."""

import sys
from pathlib import Path

import numpy as np
import pytest
import scipy.sparse as sp

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parent / "hierarchy"))
from _scenes import boxes_scene, planted_views, ring_cameras, unit  # noqa: E402
from reference.rofa import mean_loop, rofa_loop, rofa_scoped_loop, view_features_loop  # noqa: E402

from relags.config import HierarchyConfig, LiftConfig  # noqa: E402
from relags.errors import InputError  # noqa: E402
from relags.hierarchy import Hierarchy, build_hierarchy  # noqa: E402
from relags.lift import ViewRecord, aggregate_features, rofa, view_record  # noqa: E402


@pytest.mark.parametrize("seed,weight", [(0, "visible"), (1, "visible"), (2, "labelled"), (3, "labelled"),
                                         (4, "labelled_share"), (5, "labelled_share")])
def test_view_features_match_the_per_cluster_loop(seed, weight):
    rng = np.random.default_rng(seed)
    n, m, k, d = 300, 12, 7, 5
    clusters = rng.integers(0, m, n)
    labels = np.where(rng.random(n) < 0.7, rng.integers(0, k, n) % (1 + clusters % k), -1)
    visible = rng.random(n) < 0.6
    F = unit(rng.normal(size=(k, d)))
    members = np.bincount(clusters, minlength=m).astype(np.float64)
    vcount = np.bincount(clusters[visible], minlength=m).astype(np.float64)
    idx = np.flatnonzero(labels >= 0)
    rec = view_record(idx, labels[idx], clusters, members, vcount, F, 0.3, weight)
    ref = view_features_loop(clusters, labels, visible, F, 0.3, weight)
    assert rec is not None and sorted(rec.clusters.tolist()) == sorted(ref)
    for c, f in zip(rec.clusters, rec.features()):
        np.testing.assert_allclose(f, ref[int(c)], rtol=1e-6, atol=1e-9)


def test_a_ratio_below_the_threshold_is_dropped_and_the_visible_fraction_scales():
    # Cluster 0: 10 members, 8 labelled: 6 with mask 0 (0.75) and 2 with mask 1 (0.25 < 0.3); 5 visible.
    clusters = np.zeros(10, np.int64)
    labels = np.array([0, 0, 0, 0, 0, 0, 1, 1, -1, -1])
    F = np.eye(2, dtype=np.float32)
    rec = view_record(np.arange(8), labels[:8], clusters, np.array([10.0]), np.array([5.0]), F)
    np.testing.assert_allclose(rec.features(), [[0.5, 0.0]], atol=1e-12)
    assert view_record(np.arange(8), labels[:8], clusters, np.array([10.0]), np.array([0.0]), F) is None
    # lift.view_weight 'labelled': 8 of the 10 members are labelled
    rec = view_record(np.arange(8), labels[:8], clusters, np.array([10.0]), np.array([5.0]), F, weight="labelled")
    np.testing.assert_allclose(rec.features(), [[0.8, 0.0]], atol=1e-12)


def test_views_that_label_a_few_rim_gaussians_with_the_wall_weigh_little_under_labelled_weights():
    # A 20-Gaussian object, visible whole in 4 views. Two views label 15 and 12 of its Gaussians with its
    # own mask; two label only one rim Gaussian each, with the wall's mask behind it (dominant trace).
    F = np.eye(2, dtype=np.float32)  # mask 0: the object's feature, mask 1: the wall's
    clusters, members, vis = np.zeros(20, np.int64), np.array([20.0]), np.array([20.0])
    views = [(np.arange(15), np.zeros(15, np.int64)), (np.arange(12), np.zeros(12, np.int64)),
             (np.array([19]), np.array([1])), (np.array([18]), np.array([1]))]
    cos = {}
    for weight in ("visible", "labelled"):
        recs = [view_record(i, lab, clusters, members, vis, F, weight=weight) for i, lab in views]
        f, n_views, kept = rofa(recs, 1, 2)
        assert n_views[0] == 4 and kept[0] == 4  # sigma = 0: ROFA keeps every view
        cos[weight] = float(f[0] @ F[0])
    assert cos["visible"] < 0.75  # the paper's weights: each view counts as much (cos 0.71)
    assert cos["labelled"] > 0.99


def test_a_view_whose_mask_merged_the_object_into_the_wall_weighs_little_under_labelled_share():
    # A 60-Gaussian clock on a wall of 600. Two views merged its mask into the wall's (SAM
    # under-segmentation): every labelled clock Gaussian carries the wall's mask, as 580 wall
    # Gaussians do. One view gives the clock its own mask. Under 'labelled' the merged views
    # outvote it (ROFA keeps the majority); under 'labelled_share' they count 60/640 as much.
    F = np.eye(2, dtype=np.float32)  # mask 0: the wall's feature, mask 1: the clock's
    clusters = np.r_[np.zeros(600, np.int64), np.ones(60, np.int64)]
    members, vis = np.array([600.0, 60.0]), np.array([600.0, 60.0])
    merged = (np.r_[np.arange(580), np.arange(600, 660)], np.zeros(640, np.int64))
    own = (np.r_[np.arange(580), np.arange(600, 650)], np.r_[np.zeros(580, np.int64), np.ones(50, np.int64)])
    cos = {}
    for weight in ("labelled", "labelled_share"):
        recs = [view_record(i, lab, clusters, members, vis, F, weight=weight) for i, lab in (merged, merged, own)]
        f, _, _ = rofa(recs, 2, 2, center="median")
        cos[weight] = float(f[1] @ F[1])
        assert f[0] @ F[0] > 0.99  # the wall's feature is the wall's either way
    assert cos["labelled"] < 0.5
    assert cos["labelled_share"] > 0.9
    # purity 1 where the cluster holds its masks whole: the weight is 'labelled''s
    a = view_record(*own, clusters, members, vis, F, weight="labelled")
    b = view_record(*own, clusters, members, vis, F, weight="labelled_share")
    np.testing.assert_allclose(b.scale[1], a.scale[1])
    with pytest.raises(InputError, match="labelled_share"):
        view_record(*own, clusters, members, vis, F, weight="share")


def _random_records(rng, m, d, n_views, p_seen=0.7):
    recs = []
    for _ in range(n_views):
        cl = np.flatnonzero(rng.random(m) < p_seen)
        if cl.size == 0:
            continue
        k = 4
        R = sp.csr_matrix(rng.random((cl.size, k)) * (rng.random((cl.size, k)) < 0.6) + np.eye(1, k) * 0.5)
        recs.append(ViewRecord(cl, R, unit(rng.normal(size=(k, d))), rng.uniform(0.1, 1.0, cl.size)))
    return recs


@pytest.mark.parametrize("center", ["mean", "median"])
@pytest.mark.parametrize("seed,tau", [(0, 3.0), (1, 1.0), (2, 0.5), (3, 3.0)])
def test_rofa_and_mean_match_the_loop_references(seed, tau, center):
    rng = np.random.default_rng(seed)
    m, d = 15, 6
    recs = _random_records(rng, m, d, 9 if seed < 3 else 4)
    feats, nv, nk = rofa(recs, m, d, tau, "rofa", center)
    fmean, nvm, nkm = rofa(recs, m, d, tau, "mean")
    per = {c: [] for c in range(m)}
    for r in recs:
        for c, f in zip(r.clusters, r.features()):
            per[int(c)].append(f)
    dropped = 0
    for c in range(m):
        assert nv[c] == len(per[c]) == nvm[c] == nkm[c]
        if not per[c]:
            np.testing.assert_array_equal(feats[c], 0)
            continue
        ref, kept = rofa_loop(per[c], tau, center)
        np.testing.assert_allclose(feats[c], ref, rtol=1e-5, atol=1e-6)
        assert nk[c] == kept
        dropped += nv[c] - kept
        np.testing.assert_allclose(fmean[c], mean_loop(per[c]), rtol=1e-5, atol=1e-6)
    if tau < 1.5:
        assert dropped > 0, "a small tau must drop some views in this random set"


def _fragment_level(rng, n_views=8, n_objects=4, p_outlier=0.2):
    """A level of objects, each a body (cluster 2j, 40 Gaussians) and a fragment (2j + 1, 8), both
    labelled by the object's mask j in the views that see them (the fragment in a few only), with
    mask features near the object's and some replaced by outliers. Returns clusters, dense views
    [(labels, visible, F)] and the object features."""
    clusters = np.concatenate([np.full(40 if c % 2 == 0 else 8, c) for c in range(2 * n_objects)])
    n, true, views = clusters.size, unit(rng.normal(size=(n_objects, 6))), []
    for v in range(n_views):
        visible = rng.random(n) < 0.9
        visible[clusters % 2 == 1] &= rng.random() < 0.35  # fragments: seen whole in some views only
        lab = np.where(visible & (rng.random(n) < 0.8), clusters // 2, -1)
        lab[(lab >= 0) & (rng.random(n) < 0.1)] = rng.integers(0, n_objects)  # mask bleed
        F = unit(true + rng.normal(0, 0.1, true.shape))
        out = rng.random(n_objects) < p_outlier
        F[out] = unit(rng.normal(size=(int(out.sum()), 6)))
        views.append((lab, visible, F.astype(np.float32)))
    return clusters, views, true


def _lift_level(clusters, views, tau, center, scope):
    m = int(clusters.max()) + 1
    members = np.bincount(clusters, minlength=m).astype(np.float64)
    recs = []
    for lab, vis, F in views:
        idx = np.flatnonzero(lab >= 0)
        vcount = np.bincount(clusters[vis], minlength=m).astype(np.float64)
        r = view_record(idx, lab[idx], clusters, members, vcount, F, 0.3, "labelled_share", owners=True)
        if r is not None:
            recs.append(r)
    return rofa(recs, m, F.shape[1], tau, "rofa", center, scope)


@pytest.mark.parametrize("center", ["mean", "median"])
@pytest.mark.parametrize("seed,tau", [(0, 3.0), (1, 1.0), (2, 0.5), (3, 3.0)])
def test_mask_scope_rofa_matches_the_loop_reference(seed, tau, center):
    rng = np.random.default_rng(seed)
    clusters, views, _ = _fragment_level(rng, n_views=10 if seed % 2 else 7)
    for scope in ("view", "mask"):
        feats, nv, nk = _lift_level(clusters, views, tau, center, scope)
        ref = rofa_scoped_loop(clusters, views, tau, center, scope)
        for c in range(feats.shape[0]):
            f_ref, kept = ref.get(c, (None, 0))
            assert nk[c] == kept, (scope, c)
            if f_ref is None:
                np.testing.assert_array_equal(feats[c], 0)
            else:
                np.testing.assert_allclose(feats[c], f_ref, rtol=1e-5, atol=1e-6)


def test_mask_scope_rofa_takes_the_outlier_mask_off_the_fragments_the_owner_rejected_it_in():
    # 8888's door: a fragment seen by 2 views cannot judge them; the body, seen by many, rejects the
    # view whose door mask carries an outlier feature. Under 'mask' the fragment loses that view too.
    rng = np.random.default_rng(11)
    gain, dropped = [], 0
    for _ in range(6):
        clusters, views, true = _fragment_level(rng, n_views=10)
        fv, _, kv = _lift_level(clusters, views, 3.0, "median", "view")
        fm, _, km = _lift_level(clusters, views, 3.0, "median", "mask")
        frag = np.arange(1, fv.shape[0], 2)
        seen = np.linalg.norm(fm[frag], axis=1) > 0
        frag = frag[seen]
        gain.append(np.einsum("nd,nd->n", fm[frag], true[frag // 2]) - np.einsum("nd,nd->n", fv[frag], true[frag // 2]))
        dropped += int((kv - km).sum())
        body = np.arange(0, fv.shape[0], 2)
        np.testing.assert_allclose(fm[body], fv[body], atol=1e-6)  # the bodies judged for themselves already
    gain = np.concatenate(gain)
    assert dropped > 0 and (gain > 0.05).sum() >= 2, "some fragments must lose an outlier view"
    assert gain.min() > -0.05, "no fragment may move away from its object"


def _planted_records(true, outliers, rng, n_good=12, noise=0.15):
    d = true.size
    feats = [unit(true + rng.normal(0, noise, d)) for _ in range(n_good)] + list(outliers)
    recs = [ViewRecord(np.array([0]), sp.csr_matrix(np.ones((1, 1))), f[None], np.array([1.0])) for f in feats]
    return recs


def test_rofa_is_closer_to_the_true_feature_than_the_mean_with_planted_outliers():
    rng = np.random.default_rng(5)
    true = unit(rng.normal(size=16))
    out = unit(rng.normal(size=16))
    # With τ = 3 a z-score can only reach −3 for a rare outlier: k identical outliers among n views
    # score at best −sqrt((n − k)/k · (n − 1)/n), so plant 2 among 32.
    recs = _planted_records(true, [out, out], rng, n_good=30, noise=0.1)
    f_rofa, nv, nk = rofa(recs, 1, 16, 3.0, "rofa")
    f_mean, _, _ = rofa(recs, 1, 16, 3.0, "mean")
    assert nv[0] == 32 and nk[0] == 30, "both outlier views are rejected"
    np.testing.assert_allclose(f_rofa[0], mean_loop([r.F[0] for r in recs[:30]]), atol=1e-6)
    err_rofa, err_mean = 1 - float(f_rofa[0] @ true), 1 - float(f_mean[0] @ true)
    assert err_rofa < 0.6 * err_mean


def test_median_rofa_rejects_outliers_among_few_views_where_the_papers_statistics_cannot():
    # 4 good views of a window and 3 outlier views, each labelling it as a different class (the
    # case of a window seen by 7 views in a generated room): one outlier's z-score under μ and σ is
    # at most 6/√7 ≈ 2.27 < 3, so the paper's statistics keep all 7; the median and MAD reject the 3.
    rng = np.random.default_rng(7)
    true = unit(rng.normal(size=16))
    outs = [unit(rng.normal(size=16)) for _ in range(3)]
    recs = _planted_records(true, outs, rng, n_good=4, noise=0.1)
    f_mean, nv, nk_mean = rofa(recs, 1, 16, 3.0, "rofa", "mean")
    f_med, _, nk_med = rofa(recs, 1, 16, 3.0, "rofa", "median")
    assert nv[0] == 7 and nk_mean[0] == 7 and nk_med[0] == 4
    np.testing.assert_allclose(f_med[0], mean_loop([r.F[0] for r in recs[:4]]), atol=1e-6)
    assert 1 - float(f_med[0] @ true) < 0.3 * (1 - float(f_mean[0] @ true))


def test_median_rofa_weighs_the_other_views_by_their_share_so_rim_views_do_not_outvote():
    # A clock (102 Gaussians; seed 2626 has the case with two rim views): two views label 18 and 27 of
    # it with its own mask, one labels 30 as "cup" (an outlier view), four label 1–2 rim Gaussians
    # with the wall's mask. Counting each other view once, the four wall views agree, hold the
    # median, and reject the clock's own views (the feature is the wall's); weighted by their shares
    # they barely count, and only the cup view is rejected.
    clock, cup, wall = np.eye(3)
    views = [(clock, 18), (clock, 27), (cup, 30), (wall, 1), (wall, 2), (wall, 1), (wall, 2)]
    recs = [ViewRecord(np.array([0]), sp.csr_matrix(np.ones((1, 1))), unit(f + 0.3)[None], np.array([n / 102]))
            for f, n in views]
    f, nv, nk = rofa(recs, 1, 3, 3.0, "rofa", "median")
    ref, kept = rofa_loop([r.features()[0] for r in recs], 3.0, "median")
    np.testing.assert_allclose(f[0], ref, atol=1e-6)
    assert nk[0] == kept == 6 and float(f[0] @ unit(clock + 0.3)) > 0.99 > float(f[0] @ unit(wall + 0.3)) + 0.3


def test_median_rofa_keeps_all_of_three_views_that_disagree():
    # A clock fragment seen by 3 views (seed 808): two outlier views ("pillow", "trash can") and its
    # own. The MAD of 3 scores is one gap; judged by it, one view would go, and the fragment would
    # answer "pillow". Under 4 views the median ROFA keeps them all, as the paper's statistics do.
    # The two outlier features are nearer each other (cos 0.60) than the clock's (0.26 to both), so
    # the clock's own view scores lowest, 0.17 below two equal scores (MAD 0).
    pillow, trash, clock = unit(np.array([1.0, 0.5, 0.0])), unit(np.array([1.0, -0.5, 0.0])), unit(np.array([0.3, 0.0, 1.0]))
    recs = [ViewRecord(np.array([0]), sp.csr_matrix(np.ones((1, 1))), f[None], np.array([4 / 36])) for f in (pillow, trash, clock)]
    f, nv, nk = rofa(recs, 1, 3, 3.0, "rofa", "median")
    assert nv[0] == nk[0] == 3
    np.testing.assert_allclose(f[0], mean_loop([r.features()[0] for r in recs]), atol=1e-6)
    assert rofa_loop([r.features()[0] for r in recs], 3.0, "median")[1] == 3


def test_median_and_mean_rofa_agree_on_many_views_without_outliers():
    rng = np.random.default_rng(8)
    true = unit(rng.normal(size=16))
    recs = _planted_records(true, [], rng, n_good=200, noise=0.05)
    f_mean, nv, nk_mean = rofa(recs, 1, 16, 3.0, "rofa", "mean")
    f_med, _, nk_med = rofa(recs, 1, 16, 3.0, "rofa", "median")
    assert nv[0] == 200 and abs(int(nk_mean[0]) - int(nk_med[0])) <= 3
    assert float(f_med[0] @ f_mean[0]) > 1 - 1e-5


@pytest.mark.parametrize("center", ["mean", "median"])
def test_rofa_equals_the_mean_without_outliers_and_keeps_all_when_sigma_is_zero(center):
    rng = np.random.default_rng(6)
    true = unit(rng.normal(size=16))
    recs = _planted_records(true, [], rng, noise=0.05)
    f_rofa, nv, nk = rofa(recs, 1, 16, 3.0, "rofa", center)
    f_mean, _, _ = rofa(recs, 1, 16, 3.0, "mean")
    if center == "mean":
        assert nk[0] == nv[0] == 12
        np.testing.assert_allclose(f_rofa, f_mean, atol=1e-6)
    else:  # the scores' left tail is long (a noisier view lowers its own s): the MAD may cut its end
        assert nv[0] == 12 and nk[0] >= 11
        assert float(f_rofa[0] @ f_mean[0]) > 1 - 1e-3
    # Two views: σ = 0 always; the reference kept only the argmax view, ours keeps both.
    two = _planted_records(true, [], rng, n_good=2, noise=0.3)
    f2, nv2, nk2 = rofa(two, 1, 16, 3.0, "rofa", center)
    assert nv2[0] == nk2[0] == 2
    np.testing.assert_allclose(f2[0], mean_loop([r.F[0] for r in two]), atol=1e-6)
    one = two[:1]
    f1, _, nk1 = rofa(one, 1, 16, 3.0, "rofa", center)
    np.testing.assert_allclose(f1[0], one[0].F[0], atol=1e-6)
    assert nk1[0] == 1


@pytest.fixture(scope="module")
def boxes():
    scene, box, face = boxes_scene(
        [(-1.2, 0, 0), (1.2, 0, 0)], [(1, 1, 1), (1, 0.8, 1.2)], [(0.9, 0.1, 0.1), (0.1, 0.8, 0.2)]
    )
    # τ_lang = 3 can only reject a view when a cluster has ≥ 11 views: one outlier among n views
    # scores z = −(n − 1)/√n at best.
    cams = ring_cameras(12)
    rng = np.random.default_rng(3)
    cf, pf = unit(rng.normal(size=(2, 8))), unit(rng.normal(size=(12, 8)))
    outlier = unit(rng.normal(size=8))
    clean = planted_views(scene, cams, box, face, cf, pf)
    noisy = planted_views(scene, cams, box, face, cf, pf, outlier_views=(5,), outlier_feat=outlier)
    h = build_hierarchy(scene, cams, clean, HierarchyConfig())
    return scene, box, cams, clean, noisy, h, cf


def _top_class(h, box):
    return [int(np.bincount(box[h.labels[2] == c]).argmax()) for c in range(h.sizes[2].size)]


def test_lifted_top_level_features_recover_the_box_classes_and_are_unit(boxes):
    scene, box, cams, clean, _, h, cf = boxes
    res = aggregate_features(scene, cams, clean, h, LiftConfig())
    assert [f.shape for f in res.features] == [(s.size, 8) for s in h.sizes]
    for li in range(3):
        np.testing.assert_allclose(np.linalg.norm(res.features[li], axis=1), 1, atol=1e-5)
    for c, b in enumerate(_top_class(h, box)):
        np.testing.assert_allclose(res.features[2][c], cf[b], atol=1e-5)
        assert res.n_views[2][c] == res.n_views_kept[2][c] > 0


def test_rofa_rejects_planted_outlier_views_end_to_end(boxes):
    scene, box, cams, _, noisy, h, cf = boxes
    r = aggregate_features(scene, cams, noisy, h, LiftConfig(method="rofa"))
    m = aggregate_features(scene, cams, noisy, h, LiftConfig(method="mean"))
    for c, b in enumerate(_top_class(h, box)):
        np.testing.assert_allclose(r.features[2][c], cf[b], atol=1e-5)  # the outliers are gone
        assert float(m.features[2][c] @ cf[b]) < 0.999  # the mean is pulled away by them
        assert r.n_views_kept[2][c] == r.n_views[2][c] - 1 == 11


def test_lifting_without_the_cache_rasterises_again_and_agrees(boxes):
    scene, _, cams, _, noisy, h, _ = boxes
    bare = Hierarchy(h.labels, h.parents, h.sizes)
    a = aggregate_features(scene, cams, noisy, h, LiftConfig())
    b = aggregate_features(scene, cams, noisy, bare, LiftConfig(), hierarchy_cfg=HierarchyConfig())
    for li in range(3):
        np.testing.assert_allclose(a.features[li], b.features[li], atol=1e-6)
        np.testing.assert_array_equal(a.n_views_kept[li], b.n_views_kept[li])


def test_an_unknown_method_is_an_input_error(boxes):
    scene, _, cams, clean, _, h, _ = boxes
    with pytest.raises(InputError, match="lift.method"):
        aggregate_features(scene, cams, clean, h, LiftConfig(method="median"))
    with pytest.raises(InputError, match="lift.rofa_center"):
        aggregate_features(scene, cams, clean, h, LiftConfig(rofa_center="mode"))
    with pytest.raises(InputError, match="lift.rofa_scope"):
        aggregate_features(scene, cams, clean, h, LiftConfig(rofa_scope="cluster"))


def _changed_exactly_where_views_were_rejected(r, m, scope="view"):
    """ROFA's and the mean's features differ exactly for the clusters with rejected views (under
    ``scope='mask'`` also where a kept view lost a rejected mask), and ``baseline_cos`` is the
    cosine between the two; returns the number of changed clusters."""
    n_changed = 0
    for li in range(len(r.features)):
        changed = r.n_views_kept[li] < r.n_views[li]
        np.testing.assert_array_equal(r.n_views[li], m.n_views[li])
        cos = np.einsum("md,md->m", r.features[li].astype(np.float64), m.features[li].astype(np.float64))
        seen = r.n_views[li] > 0
        step = np.abs(r.features[li] - m.features[li]).max(axis=1)
        if scope == "view":
            assert (step[changed] > 1e-5).all(), "every cluster with a rejected view has another feature"  # float32 rounding: ~1e-7
        else:  # a kept view that lost a mask moves the feature too (one that lost all its masks, weighing 1e-4, may not)
            changed |= seen & (cos < 1 - 1e-5)
        np.testing.assert_array_equal(r.features[li][~changed], m.features[li][~changed])  # the same sums
        np.testing.assert_allclose(r.baseline_cos[li][seen], cos[seen], atol=1e-5)
        np.testing.assert_allclose(m.baseline_cos[li][seen], 1.0, atol=1e-5)
        n_changed += int(changed.sum())
    return n_changed


def test_rofa_changes_exactly_the_clusters_whose_planted_outlier_view_it_rejects(boxes):
    scene, _, cams, _, noisy, h, _ = boxes
    m = aggregate_features(scene, cams, noisy, h, LiftConfig(method="mean"))
    for scope in ("view", "mask"):
        r = aggregate_features(scene, cams, noisy, h, LiftConfig(method="rofa", rofa_scope=scope))
        assert _changed_exactly_where_views_were_rejected(r, m, scope) > 0


@pytest.mark.slow
@pytest.mark.parametrize("center", ["mean", "median"])
def test_rofa_changes_exactly_the_clusters_with_rejected_views_on_a_generated_scene(tmp_path, center):
    # the demo's size (24 views): clusters seen in >= 11 views, where τ_lang = 3 can reject one
    from relags.synth.synthetic import generate_dataset
    from relags.eval.diagnostics import rofa_stats
    from relags.io import read_cameras, read_gaussians, read_language_features
    from relags.prune import prune_gaussians

    from relags.config import PruneConfig

    d = generate_dataset(tmp_path, 1, "demo", seed=5, n_objects=(4, 6), outlier_share=0.05) / "scene_000"
    scene = read_gaussians(d / "model" / "point_cloud" / "iteration_30000" / "point_cloud.ply")
    cams = read_cameras(d / "model" / "cameras.json")
    views = read_language_features(d / "source" / "language_features", [c.name for c in cams])
    h = build_hierarchy(scene, cams, views, HierarchyConfig(), keep=prune_gaussians(scene, cams, PruneConfig()).kept)
    r = aggregate_features(scene, cams, views, h, LiftConfig(method="rofa", rofa_center=center))
    m = aggregate_features(scene, cams, views, h, LiftConfig(method="mean"))
    n_changed = _changed_exactly_where_views_were_rejected(r, m, LiftConfig().rofa_scope)
    stats = rofa_stats(r.n_views, r.n_views_kept, r.baseline_cos, 3.0)
    assert n_changed > 0 and stats["rofa_changed_clusters"] == n_changed
    assert stats["rofa_rejected_views"] == sum(int((a - b).sum()) for a, b in zip(r.n_views, r.n_views_kept))
    # the paper's statistics reject nothing from a cluster with fewer views than τ_lang = 3 allows;
    # the median and MAD do
    few = [(r.n_views_kept[li] < r.n_views[li])[r.n_views[li] < 11] for li in range(3)]
    assert (not any(f.any() for f in few)) if center == "mean" else any(f.any() for f in few)
