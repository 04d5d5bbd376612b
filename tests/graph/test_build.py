import threading
from http.server import ThreadingHTTPServer

import numpy as np
import pytest

from relags.config import GraphConfig, LLMConfig
from relags.graph import EDGE_COLUMNS, SceneGraph, build_scene_graph
from relags.graph.geometry import edge_descriptor
from relags.graph.vocab import PREDICATES_3DSSG
from relags.hierarchy import Hierarchy
from relags.lift import LiftResult
from relags.scene import Camera, GaussianScene

# level-2 parts: 0 floor, 1 table top, 2 table legs, 3 chair, 4 far box; objects: floor, table, chair, far box
PART_BOXES = [
    ([0, 0, -0.025], [3, 3, 0.025]),
    ([0, 0, 0.725], [0.5, 0.4, 0.025]),
    ([0, 0, 0.35], [0.45, 0.35, 0.35]),
    ([1.5, 0.2, 0.45], [0.25, 0.25, 0.45]),
    ([40, 0, 0.2], [0.2, 0.2, 0.2]),
]
OWNER = np.array([0, 1, 1, 2, 3])


def planted_scene(n_per=250, seed=0):
    rng = np.random.default_rng(seed)
    means, part = [], []
    for k, (c, h) in enumerate(PART_BOXES):
        means.append(np.asarray(c) + rng.uniform(-1, 1, (n_per, 3)) * h)
        part.append(np.full(n_per, k))
    means = np.vstack(means).astype(np.float32)
    part = np.concatenate(part)
    n = len(means)
    colors = np.array([[0.4, 0.4, 0.4], [0.8, 0.5, 0.2], [0.6, 0.3, 0.1], [0.1, 0.3, 0.9], [0.9, 0.9, 0.1]])[part]
    scene = GaussianScene(
        means=means,
        scales=np.full((n, 3), 0.04, np.float32),
        quats=np.tile(np.array([1, 0, 0, 0], np.float32), (n, 1)),
        opacities=np.full(n, 0.95, np.float32),
        sh=((colors - 0.5) / 0.28209479177387814).astype(np.float32)[:, None, :],
    )
    hier = Hierarchy.from_levels([part, part, OWNER[part]], n)
    return scene, hier


class FakeModel:
    """A duck-typed GraphModel: the embedding is the predicate 'higher than' when the source is
    higher, else 'close by' (enough to check that build wires predictions to edges)."""

    predicates = PREDICATES_3DSSG

    def __init__(self, encoder):
        self.enc = encoder
        self.calls = []

    def check(self, node_dim, encoder_name=None):
        assert node_dim == 8 and encoder_name == self.enc.name

    def predict(self, nf, ng, e, eg):
        self.calls.append((nf.shape, e.shape))
        hi, cb = self.enc.encode(["higher than", "close by"])
        return np.where((eg[:, 15] < 0)[:, None], hi, cb).astype(np.float32)


def lift_for(hier, d=8):
    feats = [np.eye(len(s), d, dtype=np.float32) for s in hier.sizes]
    return LiftResult(feats, [np.ones(len(s), np.int32) for s in hier.sizes], [np.ones(len(s), np.int32) for s in hier.sizes])


def test_inter_and_intra_object_graphs_follow_the_candidate_rule_and_the_edges_schema(hash_encoder):
    scene, hier = planted_scene()
    model = FakeModel(hash_encoder)
    sg = build_scene_graph(scene, hier, lift_for(hier), GraphConfig(), hash_encoder, model=model)
    e = sg.edges
    assert tuple(e.columns) == EDGE_COLUMNS
    top = e[e.level == 3]
    assert set(zip(top.src, top.dst)) == {(0, 1), (1, 0), (0, 2), (2, 0), (1, 2), (2, 1)}  # object 3 is 38 m away
    intra = e[e.level == 2]
    assert set(zip(intra.src, intra.dst)) == {(1, 2), (2, 1)}  # only the two parts of the table
    assert e.level.dtype == np.int32 and e.src.dtype == np.int32
    assert (e.source == "gnn").all()
    obbs = sg.obbs[3]
    np.testing.assert_allclose(np.stack(top.geometry.to_list()), edge_descriptor(obbs, top.src.to_numpy(), top.dst.to_numpy()), rtol=1e-6)
    emb = np.stack(e.embedding.to_list())
    np.testing.assert_allclose(np.linalg.norm(emb, axis=1), 1.0, atol=1e-5)
    for preds, scores, eg in zip(e.predicates, e.scores, e.geometry):
        assert len(preds) == 3 and scores == sorted(scores, reverse=True)
        assert preds[0] == ("higher than" if eg[15] < 0 else "close by")
    assert model.calls == [((4, 8), (2, 6)), ((5, 8), (2, 2))]
    # boxes: half extents of the planted parts, row-major axes
    b = sg.boxes[(sg.boxes.level == 2) & (sg.boxes.cluster_id == 1)].iloc[0]
    np.testing.assert_allclose(np.sort(b.obb_half_extents), np.sort(PART_BOXES[1][1]), rtol=0.1)
    again = SceneGraph.from_frames(e, sg.boxes)
    np.testing.assert_allclose(again.obbs[2][1].R, sg.obbs[2][1].R, atol=1e-6)


def test_the_shipped_model_is_loaded_by_default_and_checks_the_feature_dimension(minilm):
    from relags.graph.predict import SHIPPED_MODEL, ModelError

    if not SHIPPED_MODEL.is_file():
        pytest.skip("no shipped model yet")
    from test_frame import camera

    scene, hier = planted_scene()
    cams = [camera(0.0)]  # the shipped model reads boxes in the reference view's frame
    with pytest.raises(ModelError, match="relags train-gnn"):
        build_scene_graph(scene, hier, lift_for(hier), GraphConfig(), minilm, cameras=cams)
    feats = [minilm.encode(["floor", "table", "chair", "box"])[:len(s)] if len(s) == 4 else minilm.encode(["floor", "table top", "table leg", "chair", "box"]) for s in hier.sizes]
    lift = LiftResult(feats, [np.ones(len(s), np.int32) for s in hier.sizes], [np.ones(len(s), np.int32) for s in hier.sizes])
    sg = build_scene_graph(scene, hier, lift, GraphConfig(), minilm, cameras=cams)
    assert len(sg.edges) == 8 and np.stack(sg.edges.embedding.to_list()).shape == (8, 384)


def test_llm_source_renders_marks_and_lifts_planted_relations(hash_encoder, monkeypatch):
    pytest.importorskip("relags.render")
    from test_llm import FakeLLM

    import test_llm

    # planted answers in terms of this scene's level-2 parts
    monkeypatch.setattr(test_llm, "PLANTED", [(1, "on top of", 2), (3, "next to", 1), (2, "standing on", 0), (3, "standing on", 0)])
    fake = FakeLLM()
    httpd = ThreadingHTTPServer(("127.0.0.1", 0), fake.handler())
    threading.Thread(target=httpd.serve_forever, daemon=True).start()
    try:
        scene, hier = planted_scene()
        cams = []
        for eye in ([0.5, -4.0, 2.0], [3.0, -3.0, 2.5]):
            eye = np.asarray(eye)
            f = -eye / np.linalg.norm(eye)  # look at the origin
            r = np.cross(f, [0, 0, 1.0])
            r /= np.linalg.norm(r)
            d = np.cross(f, r)
            R = np.stack([r, d, f])
            V = np.eye(4)
            V[:3, :3], V[:3, 3] = R, -R @ eye
            cams.append(Camera(viewmat=V, K=np.array([[70.0, 0, 48], [0, 70.0, 36], [0, 0, 1]]), width=96, height=72))
        from relags.graph.llm import ChatClient

        client = ChatClient(f"http://127.0.0.1:{httpd.server_address[1]}/v1", "gpt-4o", sleep=lambda s: None)
        sg = build_scene_graph(scene, hier, lift_for(hier), GraphConfig(source="llm"), hash_encoder, cameras=cams, llm_cfg=LLMConfig(), llm_client=client)
    finally:
        httpd.shutdown()
        httpd.server_close()
    e = sg.edges
    assert len(fake.requests) == 2 and (e.source == "llm").all()
    got = {(lv, s, d): p[0] for lv, s, d, p in zip(e.level, e.src, e.dst, e.predicates)}
    assert got == {(2, 1, 2): "standing on", (3, 2, 1): "close by", (3, 1, 0): "standing on", (3, 2, 0): "standing on"}


def test_boxes_leave_out_the_translucent_floaters_of_a_cluster_and_fall_back_to_all_members():
    from relags.graph.build import cluster_boxes

    rng = np.random.default_rng(0)
    cup = np.c_[rng.uniform(-0.04, 0.04, (30, 2)), rng.uniform(0.75, 0.86, 30)]  # a cup on a table
    floaters = rng.uniform([-1, -1, 0.5], [1, 1, 1.3], (10, 3))  # opacity 0.005-0.05, up to a metre off
    means = np.r_[cup, floaters, floaters[:3] + 5.0]
    labels = np.r_[np.zeros(40, int), np.ones(3, int)]
    opac = np.r_[np.full(30, 0.95), rng.uniform(0.005, 0.05, 10), [0.9, 0.9, 0.01]]
    plain = cluster_boxes(means, labels, 2, 0)
    cup_box, few = cluster_boxes(means, labels, 2, 0, opacities=opac, min_opacity=0.5)
    assert plain[0].half_extents.max() > 0.5  # the floaters stretch the cup's box
    assert cup_box.half_extents.max() < 0.08 and np.allclose(cup_box.center[:2], 0, atol=0.02)
    # two opaque members are under MIN_BOX_MEMBERS: the box is fitted to all three, as without the rule
    np.testing.assert_allclose(few.center, plain[1].center)
    np.testing.assert_allclose(few.half_extents, plain[1].half_extents)
