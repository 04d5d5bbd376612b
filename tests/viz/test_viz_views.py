"""Gallery view choice, GT panels with IoU, and readable (top-k, numbered) scene graphs."""

import json
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from _viz_scene import VOCAB, FakeEncoder, FakePredicateEncoder, tiny_camera, tiny_scene, write_scene_output  # noqa: E402
from reference.viz import top_k_edges_loop  # noqa: E402

from relags import manifest as M  # noqa: E402
from relags.viz.graph_draw import graph_figure, top_k_edges  # noqa: E402
from relags.viz.layout import projected  # noqa: E402
from relags.viz.levels import ViewRender  # noqa: E402
from relags.viz.views import SceneTruth, placement_score, shown_objects  # noqa: E402


def test_placement_prefers_a_large_central_selection():
    big = np.zeros((40, 60), bool)
    big[10:30, 20:40] = True
    corner = np.zeros((40, 60), bool)
    corner[:20, :20] = True  # same area, off centre
    small = np.zeros((40, 60), bool)
    small[18:22, 28:32] = True
    assert placement_score(big) > placement_score(corner) > 0 and placement_score(big) > placement_score(small)
    assert placement_score(np.zeros((4, 4), bool)) == 0.0


def test_the_scene_view_is_the_one_showing_the_most_ground_truth_objects():
    from relags.viz.gallery import scene_view

    inst = np.array([0, 1, 2, 3, -1])
    few = np.zeros((10, 10), np.int32)  # Gaussian 0 everywhere: one object
    many = np.repeat(np.array([0, 1, 2, 3, 4]), 20).reshape(10, 10).astype(np.int32)  # four objects + none
    views = {0: ViewRender(np.zeros((10, 10, 3), np.uint8), few, np.ones((10, 10)), "a"),
             3: ViewRender(np.zeros((10, 10, 3), np.uint8), many, np.ones((10, 10)), "b")}  # fmt: skip

    class Out:
        labels = np.zeros((1, 5), np.int32)

    assert shown_objects(views[3], SceneTruth({}, inst), Out.labels[-1]) == (4, "GT objects")
    assert scene_view(views, SceneTruth({}, inst), Out) == (3, "4 GT objects, the most of 2 views tried")
    # without GT: top-level clusters; here every Gaussian is cluster 0, a tie: the first view
    assert scene_view(views, SceneTruth(), Out)[0] == 0


def _box_polygon(obj_cols):
    """Pixel polygon around the columns ``obj_cols`` of the tiny grid in the tiny camera."""
    xs = (np.array([min(obj_cols) - 0.5, max(obj_cols) + 0.5]) - 2.5) * 0.5
    ys = (np.array([-0.5, 5.5]) - 2.5) * 0.5
    corners = np.array([[x, y, 4.0] for x in xs for y in ys])
    uv = projected(corners, tiny_camera()) * [1, -1]
    (x0, y0), (x1, y1) = uv.min(0), uv.max(0)
    return [[x0, y0], [x1, y0], [x1, y1], [x0, y1]]


@pytest.mark.parametrize("cols, want", [((0, 1), "high"), ((4, 5), "zero")])
def test_a_query_with_ground_truth_shows_the_gt_mask_and_the_iou(tmp_path, monkeypatch, cols, want):
    import relags.encoders
    from relags.viz.gallery import gallery

    monkeypatch.setattr(relags.encoders, "get_encoder", lambda name="minilm": FakeEncoder())
    out = write_scene_output(tmp_path, query_levels={"box": "object", "top": "part"})
    labels = tmp_path / "inputs" / "label"
    labels.mkdir()
    frame = {"info": {"width": 96, "height": 64, "name": "v1.jpg"},
             "objects": [{"category": "box", "segmentation": _box_polygon(cols)}]}  # fmt: skip
    (labels / "frame_v1.json").write_text(json.dumps(frame))
    man = M.read_manifest(out)
    man["inputs"]["gt"]["lerf_labels"] = str(labels)
    M.write_manifest(out, man)
    titles = [t for t, _ in gallery(out, vocabulary=VOCAB, predicate_encoder=FakePredicateEncoder())]
    box = next(t for t in titles if "'box'" in t)
    assert "in view v1" in box  # the only view with GT for 'box'
    iou = float(box.rsplit("IoU ", 1)[1])
    # 'box' selects object 0 (columns 0-1): the GT box around those columns overlaps it (the blobs fill
    # about a quarter of it: IoU 0.24), the box around columns 4-5 not at all
    assert (iou > 0.15) if want == "high" else (iou == 0.0)
    assert "IoU" not in next(t for t in titles if "'top'" in t)  # no GT frame labels 'top'


def _edges(rows):
    df = pd.DataFrame([{"level": 3, "src": s, "dst": d, "predicates": p, "scores": sc} for s, d, p, sc in rows])
    return df.astype({"level": np.int32, "src": np.int32, "dst": np.int32})


def test_top_k_edges_match_the_per_node_loop_and_skip_none():
    rng = np.random.default_rng(3)
    rows = []
    for _ in range(40):
        s, d = rng.choice(8, 2, replace=False)
        none_first = rng.random() < 0.3
        preds = ["none", "left"] if none_first else ["left", "none"]
        sc = sorted(rng.random(2).round(4), reverse=True)
        rows.append((int(s), int(d), preds if rng.random() > 0.1 else ["none"], sc if rng.random() > 0.1 else sc[:1]))
    e = _edges(rows)
    best = []
    for p, sc in zip(e["predicates"], e["scores"]):
        ok = [x for pp, x in zip(p, sc) if pp != "none"]
        best.append(max(ok) if ok else None)
    for k in (1, 2, 3):
        got = set(top_k_edges(e, k).index)
        assert got == top_k_edges_loop(e["src"].tolist(), e["dst"].tolist(), best, k)
    assert all(p != "none" for p in top_k_edges(e, 2)["predicate"])


def _texts(fig):
    return {t.get_gid(): t.get_text() for t in fig.findobj() if hasattr(t, "get_text") and t.get_gid()}


def test_the_top_k_graph_numbers_its_edges_and_lists_them_in_a_legend():
    from _viz_scene import clusters_frame

    e = _edges([(0, 1, ["none", "left"], [0.9, 0.8]), (1, 0, ["right"], [0.7]), (1, 2, ["none"], [0.95]),
                (2, 0, ["close by"], [0.2])])  # fmt: skip
    t = _texts(graph_figure(clusters_frame(), e, names={(3, 0): "box", (3, 1): "ball", (3, 2): "cone"}, top_k=1))
    labels = {k: v for k, v in t.items() if k.startswith("edge-label:")}
    # 'none'-only 1->2 is never drawn; with k=1 node 0 keeps 0->1, node 1 too, node 2 keeps 2->0
    assert labels == {"edge-label:0->1": "1", "edge-label:2->0": "2"}
    assert t["legend:0"] == "1. box #0 —left 0.80→ ball #1" and t["legend:1"] == "2. cone #2 —close by 0.20→ box #0"
    assert tiny_scene().n == 36
