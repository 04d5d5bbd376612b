"""The shipped model (relags/graph/weights) on held-out synthetic scenes it was not trained on.

tests/graph/data/synthetic_holdout holds gt/3dssg of 3 of the 12 held-out scenes of MODEL_CARD.md
(``generate_dataset(..., n_scenes=12, size="tiny", seed=1)``; training used seed 0).
"""

from pathlib import Path

import torch

from relags.graph.card import pooled
from relags.graph.data import read_dataset
from relags.graph.model import torch_from_onnx
from relags.graph.predict import SHIPPED_MODEL, GraphModel
from relags.graph.train import recall_json, class_embeddings, evaluate, evaluation_graphs, torch_predictor
from relags.graph.vocab import GEOMETRIC_PREDICATES, predicate_embeddings

HOLDOUT = Path(__file__).resolve().parent / "data" / "synthetic_holdout"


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


def test_shipped_model_reaches_090_r3_on_geometric_predicates_and_an_untrained_one_does_not(minilm):
    scans = read_dataset(HOLDOUT)
    assert len(scans) == 3
    graphs = evaluation_graphs(scans, class_embeddings(scans, minilm), 0.2, 0.6, seed=1)
    pe = predicate_embeddings(minilm)
    shipped = recall_json(evaluate(GraphModel.load().predict, graphs, pe))
    r3 = pooled(shipped, GEOMETRIC_PREDICATES, 3)
    assert r3 >= 0.9, shipped["per_predicate"]
    torch.manual_seed(0)
    untrained = torch_from_onnx(SHIPPED_MODEL)
    with torch.no_grad():
        for name, p in untrained.named_parameters():  # fresh initialisation, same descriptor statistics
            mod = untrained.get_submodule(name.rsplit(".", 1)[0])
            mod.reset_parameters()
    base = recall_json(evaluate(torch_predictor(untrained), graphs, pe))
    assert pooled(base, GEOMETRIC_PREDICATES, 3) < r3 - 0.3
