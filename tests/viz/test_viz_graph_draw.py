import sys
from pathlib import Path

import numpy as np
from matplotlib.patches import Circle, FancyArrowPatch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))
from _viz_scene import EDGES, VOCAB, FakeEncoder, clusters_frame, edges_frame, features, tiny_camera  # noqa: E402
from reference.viz import separate_loop  # noqa: E402

from relags.viz.graph_draw import edge_label, graph_figure, object_graph_figure, top_ancestors  # noqa: E402
from relags.viz.layout import projected, separate, top_down  # noqa: E402
from relags.viz.names import best_names, cluster_names  # noqa: E402


def _artists(fig):
    ax = fig.axes[0]
    gid = lambda a: a.get_gid() or ""  # noqa: E731
    return {
        "nodes": {gid(p) for p in ax.patches if isinstance(p, Circle) and gid(p).startswith("node:")},
        "arrows": {gid(p) for p in ax.patches if isinstance(p, FancyArrowPatch) and gid(p).startswith("edge:")},
        "node_labels": {gid(t): t.get_text() for t in ax.texts if gid(t).startswith("node-label:")},
        "edge_labels": {gid(t): t.get_text() for t in ax.texts if gid(t).startswith("edge-label:")},
    }


def test_inter_object_graph_has_one_node_per_object_and_one_label_per_edge():
    names = cluster_names(features(), VOCAB, FakeEncoder())
    a = _artists(graph_figure(clusters_frame(), edges_frame(), names=names))
    assert a["nodes"] == {"node:0", "node:1", "node:2"}
    assert a["node_labels"] == {"node-label:0": "box #0", "node-label:1": "ball #1", "node-label:2": "cone #2"}
    top = [(s, d, p, sc) for lv, s, d, p, sc in EDGES if lv == 3]
    assert a["arrows"] == {f"edge:{s}->{d}" for s, d, _, _ in top}
    assert a["edge_labels"] == {f"edge-label:{s}->{d}": f"{p} {sc:.2f}" for s, d, p, sc in top}


def test_intra_object_graph_draws_only_that_objects_parts_and_their_edges():
    a = _artists(object_graph_figure(clusters_frame(), edges_frame(), obj=0, part_level=2))
    assert a["nodes"] == {"node:0", "node:1"}
    assert a["edge_labels"] == {"edge-label:0->1": "standing on 0.90", "edge-label:1->0": "supported by 0.85"}
    b = _artists(object_graph_figure(clusters_frame(), edges_frame(), obj=2, part_level=2))
    assert b["nodes"] == {"node:4", "node:5"} and b["edge_labels"] == {}


def test_a_graph_without_clusters_draws_nothing():
    c, e = clusters_frame(), edges_frame()
    a = _artists(graph_figure(c[c["level"] == 3].iloc[:0].assign(level=np.int32(3)), e.iloc[:0], level=3))
    assert a == {"nodes": set(), "arrows": set(), "node_labels": {}, "edge_labels": {}}


def test_top_ancestors_follow_the_parent_chain():
    np.testing.assert_array_equal(top_ancestors(clusters_frame(), 1), np.repeat(np.arange(3), 4))
    np.testing.assert_array_equal(top_ancestors(clusters_frame(), 3), np.arange(3))


def test_edge_label_is_the_top_predicate_and_its_score():
    assert edge_label(["on", "near"], [0.456, 0.1]) == "on 0.46"
    assert edge_label([], []) == "?"


def test_best_names_pick_the_closest_class_and_mark_unseen_clusters():
    emb = np.eye(3)
    names, scores = best_names(np.array([[0.1, 0.9, 0.0], [0.0, 0.0, 0.0], [-1.0, 0.0, 0.2]]), emb, ["a", "b", "c"])
    assert names == ["b", "?", "c"]
    np.testing.assert_allclose(scores[[0, 2]], [0.9 / np.hypot(0.1, 0.9), 0.2 / np.hypot(1.0, 0.2)], rtol=1e-12)
    assert np.isnan(scores[1])


def test_projected_layout_matches_the_pinhole_formula():
    cam = tiny_camera()
    pts = np.array([[0.5, -0.25, 4.0], [-1.0, 1.0, 2.0]])
    want = [[60 * 0.5 / 4 + 48, -(60 * -0.25 / 4 + 32)], [60 * -1 / 2 + 48, -(60 * 1 / 2 + 32)]]
    np.testing.assert_allclose(projected(pts, cam), want, rtol=1e-12)


def test_top_down_layout_keeps_distances_in_the_dominant_plane():
    rng = np.random.default_rng(0)
    pts = np.c_[rng.uniform(-3, 3, (20, 2)), rng.uniform(-0.01, 0.01, 20)]  # a flat scene
    xy = top_down(pts)
    d3 = np.linalg.norm(pts[:, None] - pts[None], axis=-1)
    d2 = np.linalg.norm(xy[:, None] - xy[None], axis=-1)
    np.testing.assert_allclose(d2, d3, atol=0.03)


def test_separate_matches_the_pairwise_loop_reference():
    rng = np.random.default_rng(1)
    init = np.r_[rng.uniform(0, 1, (12, 2)), [[0.5, 0.5], [0.5, 0.5]]]  # two coincident nodes
    np.testing.assert_allclose(separate(init, 0.15, 40), separate_loop(init, 0.15, 40), rtol=1e-10, atol=1e-12)


def test_separate_moves_only_overlapping_nodes_and_spaces_them():
    init = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.5, 0.5], [0.5, 0.5]])
    out = separate(init, 0.1)
    np.testing.assert_array_equal(out[:3], init[:3])
    assert np.linalg.norm(out[3] - out[4]) >= 0.1 * 0.999
    spaced = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
    np.testing.assert_array_equal(separate(spaced, 0.1), spaced)
    np.testing.assert_array_equal(separate(init, 0.1, max_nodes=4), init)  # too many nodes: left as they are
