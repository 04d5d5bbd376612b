import json

import numpy as np

from flows.cli import main


def test_train_gnn_command_writes_an_onnx_model_with_metadata_that_loads_and_predicts(cli_model):
    out, printed = cli_model
    assert "epoch   0 cosine" in printed and "epoch   1 cosine" in printed and "val R@3" in printed
    meta = json.loads(out.with_suffix(".json").read_text())
    assert meta["node_feature_dim"] == 384 and meta["rel_dim"] == 384 and meta["predicate_encoder"] == "minilm"
    assert meta["opset"] == 18 and len(meta["predicates"]) == 27 and meta["predicates"][15] == "standing on"
    assert meta["training"]["config"]["epochs"] == 2 and meta["training"]["data"]["n_scans"] == 12
    assert len(meta["training"]["history"]) == 2 and "R@3" in meta["metrics"]["holdout"]["overall"]
    card = out.with_name("MODEL_CARD.md").read_text()
    assert "## Training data" in card and "Held-out scenes" in card
    from relags.graph.predict import GraphModel

    gm = GraphModel.load(out)
    rng = np.random.default_rng(0)
    emb = gm.predict(rng.normal(size=(5, 384)).astype(np.float32), rng.normal(size=(5, 19)).astype(np.float32), np.array([[0, 1, 2], [1, 2, 0]]), rng.normal(size=(3, 19)).astype(np.float32))
    np.testing.assert_allclose(np.linalg.norm(emb, axis=1), 1.0, atol=1e-5)


def test_train_gnn_on_a_folder_without_scans_is_a_one_line_error(tmp_path, capsys):
    rc = main(["train-gnn", "--dataset", "x", "--root", str(tmp_path), "--out", str(tmp_path / "m.onnx")])
    assert rc == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "no relationships.json" in err and str(tmp_path) in err
