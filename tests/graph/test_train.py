import json

import numpy as np
import pytest
import torch

from relags.graph.data import batch_graphs, read_dataset, rotate_obbs, scan_tensors
from relags.graph.geometry import node_descriptor
from relags.graph.train import (
    TrainConfig,
    class_embeddings,
    evaluate,
    evaluation_graphs,
    loss_fn,
    predicate_recall,
    torch_predictor,
    train,
)
from relags.graph.vocab import PREDICATES_3DSSG, predicate_embeddings


def test_reading_3dssg_scans_recovers_planted_objects_and_relationships(fixture_scans):
    scans = read_dataset(fixture_scans[0])
    assert len(scans) == 12
    s = scans[0]
    assert s.labels[0] == "floor"
    np.testing.assert_allclose(s.obbs[0].half_extents[:2], [3.0, 3.0], rtol=0.05)  # 6 m floor, HALF extents
    rel = json.loads((fixture_scans[0] / "relationships.json").read_text())["scans"][0]["relationships"]
    got = {(int(s.object_ids[a]), int(s.object_ids[b]), PREDICATES_3DSSG[p]) for a, b, p in s.relations}
    assert got == {(r[0], r[1], r[3]) for r in rel}


def test_graph_tensors_label_unannotated_candidates_none_and_keep_every_annotated_pair(fixture_scans, hash_encoder):
    scan = read_dataset(fixture_scans[0])[1]
    emb = class_embeddings([scan], hash_encoder)
    g = scan_tensors(scan, emb, np.random.default_rng(0), max_gap=0.2)
    pairs = {tuple(p) for p in g.edges.T.tolist()}
    assert {(a, b) for a, b, _ in scan.relations.tolist()} <= pairs
    for k, (a, b) in enumerate(g.edges.T.tolist()):
        annotated = {p for x, y, p in scan.relations.tolist() if (x, y) == (a, b)}
        assert set(np.flatnonzero(g.positives[k])) == (annotated or {0})
    bg = batch_graphs([g, g])
    assert bg.edges.shape[1] == 2 * g.edges.shape[1] and bg.edges.max() == 2 * len(scan.labels) - 1


def test_none_ratio_keeps_every_annotated_pair_and_at_most_that_many_none_pairs_each(fixture_scans, hash_encoder):
    scan = read_dataset(fixture_scans[0])[1]
    emb = class_embeddings([scan], hash_encoder)
    full = scan_tensors(scan, emb, np.random.default_rng(0), max_gap=5.0)
    annotated = {(a, b) for a, b, _ in scan.relations.tolist()}
    n_none = lambda g: int(sum(1 for a, b in g.edges.T.tolist() if (a, b) not in annotated))  # noqa: E731
    assert n_none(full) > 0.5 * len(annotated)  # a room's far pairs: there is something to thin out
    draws = [scan_tensors(scan, emb, np.random.default_rng(s), max_gap=5.0, none_ratio=0.5) for s in range(3)]
    for g in draws:
        pairs = {tuple(p) for p in g.edges.T.tolist()}
        assert annotated <= pairs and pairs <= {tuple(p) for p in full.edges.T.tolist()}
        assert n_none(g) == int(0.5 * len(annotated))
        for k, (a, b) in enumerate(g.edges.T.tolist()):  # labels unchanged by the thinning
            j = [tuple(p) for p in full.edges.T.tolist()].index((a, b))
            assert (g.positives[k] == full.positives[j]).all()
    assert len({tuple(map(tuple, g.edges.T.tolist())) for g in draws}) > 1  # redrawn with the generator


def test_rotation_about_the_vertical_keeps_sizes_and_heights():
    from relags.graph.geometry import OBB

    boxes = [OBB.axis_aligned([1, 2, 0.5], [0.4, 0.2, 0.5]), OBB.axis_aligned([-1, 0, 1], [0.1, 0.3, 0.2])]
    rb = rotate_obbs(boxes, 0.6)
    a, b = node_descriptor(boxes), node_descriptor(rb)
    np.testing.assert_allclose(b[:, 2:13], a[:, 2:13], rtol=1e-5)  # z, sizes, logs, ratios, volume
    np.testing.assert_allclose(np.linalg.norm(b[:, :2], axis=1), np.linalg.norm(a[:, :2], axis=1), rtol=1e-5)


def test_predicate_recall_counts_ranks_per_scan():
    pred = np.eye(4, dtype=np.float32)
    emb = np.array([[1, 0.5, 0.2, 0], [0, 0, 0, 1], [0.1, 0.2, 0.3, 1]], np.float32)
    pos = np.zeros((3, 4), bool)
    pos[0, 2] = True  # rank 3
    pos[1, 0] = True  # rank 2 (tie with 1 and 2 at 0 counts as ties-not-ahead)
    pos[2, 0] = True  # rank 4
    r = predicate_recall(emb, pred, pos, np.array([0, 1, 1]), ["a", "b", "c", "d"], ks=(1, 3))
    assert r.overall[3] == pytest.approx((1.0 + 0.5) / 2)
    assert r.overall[1] == 0.0
    assert r.per_predicate["a"][3] == 0.5 and r.counts == {"a": 2, "c": 1}


def test_infonce_is_lower_when_the_positive_predicate_is_nearest():
    pred = torch.nn.functional.normalize(torch.eye(5), dim=1)
    pos = torch.zeros(1, 5, dtype=torch.bool)
    pos[0, 1] = True
    good = loss_fn(pred[1:2], pos, pred, "infonce", 0.07)
    bad = loss_fn(pred[3:4], pos, pred, "infonce", 0.07)
    assert float(good) < 1e-3 < float(bad)
    assert float(loss_fn(pred[1:2], pos, pred, "cosine", 0.07)) == pytest.approx(0.0, abs=1e-6)


def test_training_is_deterministic_for_a_seed(fixture_scans, hash_encoder):
    scans = read_dataset(fixture_scans[0])[:5]
    cfg = TrainConfig(epochs=2, cosine_epochs=1, seed=4)
    a = train(scans, hash_encoder, cfg)
    b = train(scans, hash_encoder, cfg)
    for (na, pa), (_, pb) in zip(a.model.state_dict().items(), b.model.state_dict().items()):
        assert torch.equal(pa, pb), na
    assert [h["loss"] for h in a.history] == [h["loss"] for h in b.history]
    assert a.val_scans == b.val_scans and len(a.val_scans) == 1


def test_trained_network_beats_an_untrained_one_on_held_out_scans(fixture_scans, minilm):
    tr = read_dataset(fixture_scans[0])
    ho = read_dataset(fixture_scans[1])
    res = train(tr, minilm, TrainConfig(epochs=24, cosine_epochs=6, seed=0))
    graphs = evaluation_graphs(ho, class_embeddings(ho, minilm), 0.2, 0.6, seed=1)
    pe = predicate_embeddings(minilm)
    trained = evaluate(torch_predictor(res.model), graphs, pe).overall[3]
    from relags.graph.model import GNNConfig, RelationGNN

    torch.manual_seed(11)
    untrained_model = RelationGNN(GNNConfig(node_dim=minilm.dim, rel_dim=minilm.dim))
    untrained_model.load_state_dict({**untrained_model.state_dict(), **{k: v for k, v in res.model.state_dict().items() if "geo_" in k and k.endswith(("mean", "std"))}})
    untrained = evaluate(torch_predictor(untrained_model), graphs, pe).overall[3]
    print("held-out R@3 trained", trained, "untrained", untrained)
    assert trained > 0.6
    assert trained > untrained + 0.3
    assert len(res.history) == 24 and all(np.isfinite(h["loss"]) for h in res.history)
    assert res.history[0]["loss_kind"] == "cosine" and res.history[6]["loss_kind"] == "infonce"


def test_predicate_embeddings_are_the_encoders_vectors_and_nothing_is_written(tmp_path, monkeypatch, hash_encoder):
    monkeypatch.setenv("HOME", str(tmp_path))
    a = predicate_embeddings(hash_encoder)
    np.testing.assert_array_equal(a, hash_encoder.encode(list(PREDICATES_3DSSG)))
    assert a.shape == (27, 16) and a.dtype == np.float32
    assert list(tmp_path.rglob("*")) == []  # no cache file: nothing outside the call decides the bits


def test_vocabulary_matches_the_published_predicate_list(vocab_dir):
    assert PREDICATES_3DSSG == tuple(l.strip() for l in (vocab_dir / "3dssg_predicates.txt").read_text().splitlines() if l.strip())
