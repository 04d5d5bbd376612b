"""The load stage refuses language features that the configured encoders or graph model cannot take,
in one line naming both dimensions, before prune renders a view."""

from __future__ import annotations

import dataclasses
import json
import shutil
import sys
from pathlib import Path

import numpy as np
import pytest

from relags import pipeline as P
from relags.config import RunConfig, load_config
from relags.errors import InputError

sys.path.insert(0, str(Path(__file__).parent / "flows"))
from tiny_synth import tiny_dataset  # noqa: E402

OPENCLIP = "open_clip:ViT-B-16:/nowhere/open_clip_pytorch_model.bin"  # its dimension comes from the config alone


@pytest.fixture(scope="module")
def langsplat_512(tmp_path_factory):
    """The tiny synthetic scene with its _f.npy rewritten as 512-d unit rows (LangSplat's width)."""
    from relags.synth import synthetic

    inp = synthetic.load_inputs(synthetic.list_scenes(tiny_dataset(tmp_path_factory.getbasetemp()))[0])
    lang = tmp_path_factory.mktemp("lang512") / "language_features"
    shutil.copytree(inp.language, lang)
    rng = np.random.default_rng(0)
    for f in sorted(lang.glob("*_f.npy")):
        k = np.load(f).shape[0]
        x = rng.normal(size=(k, 512)).astype(np.float32)
        np.save(f, x / np.linalg.norm(x, axis=1, keepdims=True))
    return dataclasses.replace(inp, language=lang)


def test_load_refuses_512_d_features_with_the_384_d_default_encoder_naming_both(langsplat_512, tmp_path):
    out = tmp_path / "out"
    with pytest.raises(InputError) as e:
        P.process_scene(langsplat_512, RunConfig(), out)
    msg = str(e.value)
    assert "language features are 512-d" in msg and "'minilm' gives 384-d" in msg and "open_clip:ViT-B-16" in msg
    assert str(langsplat_512.language) in msg and "\n" not in msg
    man = json.loads((out / "manifest.json").read_text())
    assert man["stages"]["load"]["status"] == "failed" and "prune" not in man["stages"]
    assert not (out / "gaussians.parquet").exists()  # nothing was rendered or written


def test_load_accepts_512_d_features_with_open_clip_and_then_checks_the_graph_model(langsplat_512, tmp_path):
    from relags.graph.predict import SHIPPED_MODEL

    cfg = load_config(None, [f"encoder.text={OPENCLIP}"])
    ctx = P.make_context(langsplat_512, cfg, None)
    with pytest.raises(InputError) as e:  # the shipped GNN is 384-d
        P.run_stage(ctx, "load")
    assert "graph model expects 384-d node features, the language features are 512-d" in str(e.value)
    assert str(SHIPPED_MODEL.with_suffix(".json")) in str(e.value)
    P.run_stage(P.make_context(langsplat_512, load_config(None, [f"encoder.text={OPENCLIP}", "graph.source=llm"])), "load")


def test_load_refuses_a_predicate_encoder_of_another_width_than_the_graph_model(langsplat_512, tmp_path):
    meta = tmp_path / "m.json"
    meta.write_text(json.dumps({"node_feature_dim": 512, "rel_dim": 512, "predicate_encoder": "x"}))
    cfg = load_config(None, [f"encoder.text={OPENCLIP}", f"graph.model={tmp_path / 'm.onnx'}"])
    with pytest.raises(InputError, match=r"graph model gives 512-d relation embeddings, encoder.predicate 'minilm' gives 384-d"):
        P.run_stage(P.make_context(langsplat_512, cfg), "load")


def test_auto_relevancy_uses_lerf_negatives_for_open_clip_only():
    from relags.query import level_scores, uses_lerf
    from relags.query_search import lerf_relevancy

    assert RunConfig().query.relevancy == "auto"
    assert uses_lerf("auto", OPENCLIP) and not uses_lerf("auto", "minilm") and uses_lerf("lerf", "minilm")
    assert not uses_lerf("cosine", OPENCLIP)
    rng = np.random.default_rng(1)
    f = [rng.normal(size=(5, 8))]
    t, neg = rng.normal(size=8), rng.normal(size=(4, 8))
    np.testing.assert_array_equal(level_scores(f, t, "auto", neg)[0], lerf_relevancy(f[0], t, neg))
    np.testing.assert_array_equal(level_scores(f, t, "auto", None)[0], level_scores(f, t, "cosine")[0])


# ---- encoder.text=auto: the features' record (relags_features.json, written by relags preprocess)


def _with_record(langsplat_512, tmp_path, encoder: str | None, dim: int | None = 512):
    from relags.preprocess.record import FORMAT, RECORD

    lang = tmp_path / "language_features"
    shutil.copytree(langsplat_512.language, lang)
    (lang / RECORD).write_text(json.dumps({"format": FORMAT, "encoder": encoder, "dim": dim}))
    return dataclasses.replace(langsplat_512, language=lang)


def _checkpoint(tmp_path) -> str:
    ckpt = tmp_path / "models" / "open_clip_pytorch_model.bin"
    ckpt.parent.mkdir()
    ckpt.write_bytes(b"not read at load")  # the load stage only looks for it
    return f"open_clip:ViT-B-16:{ckpt}"


def test_auto_takes_the_recorded_encoder_then_refuses_the_384_d_gnn_naming_what_to_pass(langsplat_512, tmp_path):
    spec = _checkpoint(tmp_path)
    inp = _with_record(langsplat_512, tmp_path, spec)
    ctx = P.make_context(inp, RunConfig(), None)
    assert ctx.cfg.encoder.text == spec and ctx.cfg.encoder.predicate == "minilm"  # the shipped GNN records no spec
    with pytest.raises(InputError) as e:
        P.run_stage(ctx, "load")
    msg = str(e.value)
    assert "graph model expects 384-d node features, the language features are 512-d (it was trained on 'minilm' ones)" in msg
    assert f"relags train-gnn --encoder {spec}" in msg and "--set graph.model=" in msg and "graph.source=llm" in msg
    assert "\n" not in msg
    P.run_stage(P.make_context(inp, load_config(None, ["graph.source=llm"])), "load")  # no GNN: the load passes
    P.run_stage(P.make_context(inp, RunConfig(), stages=("load", "prune", "hierarchy", "lift")), "load")  # no graph stage


def test_an_explicit_text_encoder_is_kept_and_still_refused_when_it_does_not_fit(langsplat_512, tmp_path):
    spec = _checkpoint(tmp_path)
    inp = _with_record(langsplat_512, tmp_path, spec)
    ctx = P.make_context(inp, load_config(None, ["encoder.text=minilm"]), None)
    assert ctx.cfg.encoder.text == "minilm"
    with pytest.raises(InputError, match=rf"512-d but encoder.text 'minilm' gives 384-d: relags_features.json says .*{spec}"):
        P.run_stage(ctx, "load")


def test_a_record_whose_checkpoint_is_gone_or_whose_dimension_is_wrong_is_refused_at_load(langsplat_512, tmp_path):
    gone = "open_clip:ViT-B-16:/nowhere/open_clip_pytorch_model.bin"
    inp = _with_record(langsplat_512, tmp_path / "a", gone)
    with pytest.raises(InputError, match=r"relags_features.json: the features' encoder .* is not on this machine"):
        P.run_stage(P.make_context(inp, RunConfig()), "load")
    inp = _with_record(langsplat_512, tmp_path / "b", _checkpoint(tmp_path), dim=384)
    with pytest.raises(InputError, match=r"relags_features.json: records 384-d features .* the _f.npy rows are 512-d"):
        P.run_stage(P.make_context(inp, RunConfig()), "load")


def test_features_of_random_weight_models_resolve_to_minilm_and_are_refused_saying_why(langsplat_512, tmp_path):
    inp = _with_record(langsplat_512, tmp_path, None)
    ctx = P.make_context(inp, RunConfig(), None)
    assert ctx.cfg.encoder.text == "minilm"
    with pytest.raises(InputError, match=r"'minilm' gives 384-d: relags_features.json says they were made by random-weight models"):
        P.run_stage(ctx, "load")


def test_a_malformed_record_resolves_to_minilm_and_is_refused_at_load_naming_it(langsplat_512, tmp_path):
    from relags.preprocess.record import RECORD

    inp = _with_record(langsplat_512, tmp_path, None)
    (inp.language / RECORD).write_text("{not json")
    ctx = P.make_context(inp, RunConfig(), None)  # planning never raises on it
    assert ctx.cfg.encoder.text == "minilm"
    with pytest.raises(InputError, match=rf"{RECORD}: malformed features record"):
        P.run_stage(ctx, "load")


def test_auto_predicate_is_the_spec_the_graph_model_records(tmp_path):
    from relags.encoder_fit import resolve_auto

    spec = "open_clip:ViT-B-16:/m/open_clip_pytorch_model.bin"
    (tmp_path / "g.json").write_text(json.dumps({"node_feature_dim": 512, "rel_dim": 512, "predicate_encoder_spec": spec}))
    cfg = load_config(None, [f"graph.model={tmp_path / 'g.onnx'}"])
    assert resolve_auto(cfg, None).encoder.predicate == spec
    assert resolve_auto(load_config(None, [f"graph.model={tmp_path / 'g.onnx'}", "graph.source=llm"]), None).encoder.predicate == "minilm"
    assert resolve_auto(load_config(None, [f"graph.model={tmp_path / 'g.onnx'}", "encoder.predicate=x"]), None).encoder.predicate == "x"
    assert resolve_auto(RunConfig(), None).encoder == dataclasses.replace(RunConfig().encoder, text="minilm", predicate="minilm")
