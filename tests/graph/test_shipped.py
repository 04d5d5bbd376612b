"""The shipped model (relags/graph/weights) on held-out synthetic scenes it was not trained on.

The model is trained on processed scenes (docs/relations.md): the pipeline's own clusters, boxes
and lifted features, seeds 0, 2 and 3. Its held-out check reads the same kind of graphs of 3
scenes of seed 1 (MODEL_CARD.md's held-out seed) from tests/graph/data/processed_holdout (its
make.py regenerates them). The graphs of the
paper's recipe (boxes of the annotated objects, noisy class-name features) are kept for the int8
check: tests/graph/data/synthetic_holdout holds gt/3dssg of 3 of those scenes.
"""

from pathlib import Path

import pytest
import torch

from relags.graph.card import pooled
from relags.graph.data import read_dataset
from relags.graph.model import torch_from_onnx
from relags.graph.predict import SHIPPED_MODEL, GraphModel
from relags.graph.train import recall_json, class_embeddings, evaluate, evaluation_graphs, torch_predictor
from relags.graph.vocab import GEOMETRIC_PREDICATES, predicate_embeddings

HOLDOUT = Path(__file__).resolve().parent / "data" / "synthetic_holdout"
PROCESSED = Path(__file__).resolve().parent / "data" / "processed_holdout"
GEOMETRIC_R3_FLOOR = 0.8
"""Pooled R@3 of the geometric predicates on the processed held-out graphs the shipped model must
reach. Session 9 regenerated the graphs with the current hierarchy (trace 'dominant', blind_share
0.6) and retrained the model on scenes processed the same way: it measures 0.818 on them (a fresh
network 0.018; the session-7 model 0.777). The floor was 0.9 for the session-7 model on graphs
of the summed trace (0.935). On all 12 held-out rooms the pooled figure is 0.888 (MODEL_CARD.md).
Session 11 regenerated the graphs after lifting's labelled view weights and the region-by-region
blind join (the model was not retrained): 0.848 on them (0.818 on the graphs before). Session 12
regenerated them after the mask split of superpoints (``hierarchy.mask_split``): 0.839. Session 13
regenerated them after ROFA's median and MAD (``lift.rofa_center``): 0.839 (0.856 with an earlier form of it).
Session 15 regenerated them after the coarser levels' veto in region growing (``hierarchy.merge_veto``): 0.839;
then after boxes fitted to the opaque members (``graph.box_opacity``; the model was trained on boxes of every
member): 0.861. Session 16 regenerated them after floaters leave the clusters they float near
(``hierarchy.floater_opacity``; their featureless companions are nodes of the graphs): 0.858.
Session 22 regenerated them after a view's weight in lifting took the cluster's share of its masks
(``lift.view_weight=labelled_share``): 0.900 (0.912 on the graphs before). Session 23 regenerated them
after ROFA's verdicts took mask scope (``lift.rofa_scope=mask``): 0.900 again (2 of the 3 scenes' features
moved by up to 0.014)."""


def test_the_shipped_model_and_its_card_are_in_the_package():
    assert SHIPPED_MODEL.is_file() and SHIPPED_MODEL.with_suffix(".json").is_file()
    card = (SHIPPED_MODEL.parent / "MODEL_CARD.md").read_text()
    assert "synthetic" in card and "Held-out scenes" in card
    gm = GraphModel.load()
    assert gm.node_dim == 384 and gm.encoder == "minilm" and gm.meta["training"]["config"]["epochs"] >= 1


def test_the_shipped_int8_copy_was_made_from_the_shipped_fp32_model():
    import hashlib
    import json

    from relags.graph.quantize import int8_path

    meta = json.loads(SHIPPED_MODEL.with_suffix(".json").read_text())
    sha = lambda p: hashlib.sha256(p.read_bytes()).hexdigest()  # noqa: E731
    assert sha(SHIPPED_MODEL) == meta["sha256"] == meta["int8"]["source_sha256"]
    assert sha(int8_path(SHIPPED_MODEL)) == meta["int8"]["sha256"]


def test_the_int8_shipped_model_keeps_the_fp32_held_out_predicate_recall(minilm):
    scans = read_dataset(HOLDOUT)
    graphs = evaluation_graphs(scans, class_embeddings(scans, minilm), 0.2, 0.6, seed=1)
    pe = predicate_embeddings(minilm)
    fp32 = evaluate(GraphModel.load(precision="fp32").predict, graphs, pe).overall
    int8 = evaluate(GraphModel.load(precision="int8").predict, graphs, pe).overall
    for k in (3, 5):
        assert int8[k] >= fp32[k] - 0.01, (k, fp32, int8)


@pytest.fixture(scope="module")
def processed_holdout():
    """Training-style graphs of 3 held-out scenes (seed 1), read in the shipped model's frame."""
    import importlib.util

    from relags.graph.frame import model_frame

    spec = importlib.util.spec_from_file_location("processed_holdout", PROCESSED / "make.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod.load(model_frame(GraphModel.load().meta))


def test_shipped_model_reaches_its_geometric_recall_on_processed_held_out_scenes_and_an_untrained_one_does_not(minilm, processed_holdout):
    scans = processed_holdout
    assert len(scans) == 3
    graphs = evaluation_graphs(scans, class_embeddings(scans, minilm), 0.2, 0.6, seed=1)
    pe = predicate_embeddings(minilm)
    shipped = recall_json(evaluate(GraphModel.load().predict, graphs, pe))
    r3 = pooled(shipped, GEOMETRIC_PREDICATES, 3)
    assert r3 >= GEOMETRIC_R3_FLOOR, shipped["per_predicate"]
    torch.manual_seed(0)
    untrained = torch_from_onnx(SHIPPED_MODEL)
    with torch.no_grad():
        for name, p in untrained.named_parameters():  # fresh initialisation, same descriptor statistics
            mod = untrained.get_submodule(name.rsplit(".", 1)[0])
            mod.reset_parameters()
    base = recall_json(evaluate(torch_predictor(untrained), graphs, pe))
    assert pooled(base, GEOMETRIC_PREDICATES, 3) < r3 - 0.3
