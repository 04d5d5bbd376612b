import numpy as np
import pytest
import torch

from reference.graph_model import edge_attention_loop
from relags.graph.model import GNNConfig, RelationGNN, edge_attention, scatter_softmax
from relags.graph.predict import GraphModel, ModelError


def random_graph(m, e, d, seed):
    rng = np.random.default_rng(seed)
    edges = rng.integers(0, m, (2, e)).astype(np.int64)
    return (
        rng.normal(size=(m, d)).astype(np.float32),
        rng.normal(size=(m, 19)).astype(np.float32),
        edges,
        rng.normal(size=(e, 19)).astype(np.float32),
    )


def test_edge_attention_matches_the_loop_reference_and_gives_zero_messages_without_incoming_edges():
    rng = np.random.default_rng(0)
    m, e, heads, width = 6, 14, 4, 16
    src = rng.integers(0, 5, e)
    dst = rng.integers(0, 5, e)  # node 5 never receives an edge
    dst[:3] = 2  # repeated targets
    q, k, v = (rng.normal(size=(m, width)) for _ in range(3))
    pe = rng.normal(size=(e, width))
    t = lambda a: torch.as_tensor(a, dtype=torch.float64)  # noqa: E731
    got = edge_attention(t(q), t(k), t(v), t(pe), torch.as_tensor(src), torch.as_tensor(dst), m, heads).numpy()
    want = edge_attention_loop(q, k, v, pe, src, dst, m, heads)
    np.testing.assert_allclose(got, want, rtol=1e-10, atol=1e-12)
    assert np.all(got[5] == 0)


def test_scatter_softmax_sums_to_one_per_target_and_head():
    logits = torch.tensor([[1.0, 50.0], [2.0, -50.0], [3.0, 0.0], [100.0, 1.0]])
    idx = torch.tensor([0, 0, 1, 0])
    a = scatter_softmax(logits, idx, 3)
    sums = torch.zeros(3, 2).index_add(0, idx, a)
    np.testing.assert_allclose(sums[:2].numpy(), 1.0, atol=1e-6)
    np.testing.assert_allclose(a[2].numpy(), [1.0, 1.0])


def test_output_embeddings_are_unit_length_and_have_the_predicate_dimension():
    torch.manual_seed(0)
    model = RelationGNN(GNNConfig(node_dim=24, rel_dim=12)).eval()
    with torch.no_grad():
        out = model(*map(torch.from_numpy, random_graph(9, 30, 24, 1)))
    assert out.shape == (30, 12)
    np.testing.assert_allclose(torch.linalg.vector_norm(out, dim=1).numpy(), 1.0, atol=1e-5)


@pytest.fixture(scope="module")
def exported(cli_model):
    """The CLI-trained ONNX model and the torch module rebuilt from its weights."""
    from relags.graph.model import torch_from_onnx

    path = cli_model[0]
    return torch_from_onnx(path), path


@pytest.mark.parametrize("m,e", [(2, 2), (5, 40), (60, 700), (1, 1), (3, 1), (17, 5)])
def test_onnxruntime_and_torch_agree_on_random_graphs_of_varying_sizes(exported, m, e):
    # random edges repeat (src, dst) pairs and targets: index_add's ScatterND must sum repeats
    model, path = exported
    gm = GraphModel.load(path, precision="fp32")
    g = random_graph(m, e, 384, seed=m * 1000 + e)
    with torch.no_grad():
        want = model(*map(torch.from_numpy, g)).numpy()
    np.testing.assert_allclose(gm.predict(*g), want, atol=1e-5, rtol=0)


@pytest.mark.parametrize("m,e", [(5, 40), (60, 700), (1, 1)])
def test_the_int8_copy_written_by_train_gnn_agrees_with_the_fp32_model_in_direction(exported, m, e):
    from relags.graph.quantize import int8_path

    path = exported[1]
    assert int8_path(path).is_file()
    q = GraphModel.load(path)
    assert q.precision == "int8"
    g = random_graph(m, e, 384, seed=m * 1000 + e + 1)
    a, b = GraphModel.load(path, precision="fp32").predict(*g), q.predict(*g)
    assert not np.array_equal(a, b)  # it is another computation ...
    assert (a * b).sum(1).min() > 0.98  # ... of nearly the same unit vectors


def test_a_model_without_its_int8_copy_is_quantised_on_the_fly_identically(exported, tmp_path):
    import json
    import shutil

    path = exported[1]
    for suffix in (".onnx", ".json"):
        shutil.copy(path.with_suffix(suffix), tmp_path / f"m{suffix}")
    g = random_graph(7, 30, 384, seed=5)
    fly = GraphModel.load(tmp_path / "m.onnx").predict(*g)
    np.testing.assert_array_equal(fly, GraphModel.load(path).predict(*g))  # quantisation is deterministic
    meta = json.loads(path.with_suffix(".json").read_text())
    assert meta["int8"]["source_sha256"] == meta["sha256"]
    shutil.copy(path.with_name("model.int8.onnx"), tmp_path / "m.int8.onnx")
    meta["int8"]["source_sha256"] = "0" * 64  # a stale copy is not used
    (tmp_path / "m.json").write_text(json.dumps(meta))
    np.testing.assert_array_equal(GraphModel.load(tmp_path / "m.onnx").predict(*g), fly)
    with pytest.raises(ModelError.__mro__[1], match="precision must be one of"):
        GraphModel.load(path, precision="fp16")


def test_predict_with_no_edges_returns_an_empty_array(exported):
    gm = GraphModel.load(exported[1])
    nf, ng, _, _ = random_graph(4, 1, 384, 0)
    assert gm.predict(nf, ng, np.zeros((2, 0), np.int64), np.zeros((0, 19), np.float32)).shape == (0, 384)


def test_a_feature_dimension_or_encoder_mismatch_is_a_clear_error_pointing_to_train_gnn(exported):
    gm = GraphModel.load(exported[1])
    nf, ng, e, eg = random_graph(4, 6, 32, 0)
    with pytest.raises(ModelError, match="384-d node features but got 32-d.*relags train-gnn"):
        gm.predict(nf, ng, e, eg)
    with pytest.raises(ModelError, match="predicate encoder 'minilm', not 'jina'.*relags train-gnn"):
        gm.check(384, "jina")
    gm.check(384, "minilm")


def test_loading_a_missing_model_names_the_file_and_says_how_to_train_one(tmp_path):
    with pytest.raises(ModelError, match=r"nope\.onnx: graph model not found; train one .*relags train-gnn"):
        GraphModel.load(tmp_path / "nope.onnx")


def test_predictions_are_the_same_bytes_on_every_run_and_thread_count_on_busy_cpus(exported):
    # onnxruntime's ScatterND(add) / ScatterElements(max) CPU kernels race with more than one
    # intra-op thread (lost updates, onnxruntime #18048): on more, the graph runs cut at them
    import subprocess
    import sys

    from relags.graph.split_session import SplitSession

    path = exported[1]
    m = 60
    src, dst = np.nonzero(~np.eye(m, dtype=bool))  # every ordered pair: each node receives 59 edges
    nf, ng, _, _ = random_graph(m, 1, 384, seed=11)
    eg = np.random.default_rng(12).normal(size=(src.size, 19)).astype(np.float32)
    e = np.stack([src, dst]).astype(np.int64)
    busy = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(2)]
    try:
        for precision in ("fp32", "int8"):
            one = GraphModel.load(path, precision=precision, threads=1)
            assert not isinstance(one._session, SplitSession)  # one thread: the plain session, the reference
            want = one.predict(nf, ng, e, eg)
            for threads in (2, 3):
                gm = GraphModel.load(path, precision=precision, threads=threads)
                assert isinstance(gm._session, SplitSession)
                for _ in range(4):
                    np.testing.assert_array_equal(gm.predict(nf, ng, e, eg), want)
    finally:
        for p in busy:
            p.kill()


def test_the_split_session_cuts_at_every_scatter_and_equals_the_whole_graph_on_one_thread(exported):
    import onnx
    import onnxruntime as ort

    from relags.graph.split_session import SplitSession, scatter_nodes

    path = exported[1]
    assert len(scatter_nodes(onnx.load(str(path)))) == 3  # softmax max, softmax sum, message sum

    def make(model, n=1):
        o = ort.SessionOptions()
        o.intra_op_num_threads = n
        return ort.InferenceSession(model, sess_options=o, providers=["CPUExecutionProvider"])

    whole = make(str(path))
    split = SplitSession(path, lambda b: make(b, 2))
    assert [s[0] for s in split.steps] == ["onnx", "scatter", "onnx", "scatter", "onnx", "scatter", "onnx"]
    for m, n_e in [(2, 2), (6, 40), (30, 500)]:
        nf, ng, ed, eg = random_graph(m, n_e, 384, seed=m + n_e)
        ed[1, :3] = 0  # repeated targets; some nodes receive nothing
        feeds = {"node_feat": nf, "node_geom": ng, "edge_index": ed, "edge_geom": eg}
        np.testing.assert_array_equal(split.run(None, feeds)[0], whole.run(None, feeds)[0])
