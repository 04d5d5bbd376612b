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
    model, path = exported
    gm = GraphModel.load(path)
    g = random_graph(m, e, 384, seed=m * 1000 + e)
    with torch.no_grad():
        want = model(*map(torch.from_numpy, g)).numpy()
    np.testing.assert_allclose(gm.predict(*g), want, atol=1e-5, rtol=0)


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
