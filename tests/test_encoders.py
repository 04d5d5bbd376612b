"""Text encoders: the same text gives the same bits whatever torch's thread count, and so does the
predicate cache (its file holds whichever process wrote it first)."""

from __future__ import annotations

import numpy as np
import pytest

from relags.graph.vocab import PREDICATES_3DSSG

torch = pytest.importorskip("torch")


@pytest.fixture(scope="module")
def minilm_model():
    """The shipped MiniLM sentence-transformers model (shared; each test wraps it in fresh encoders)."""
    from relags.encoders import get_encoder

    return get_encoder("minilm")._model


@pytest.fixture
def threads():
    """Set torch's thread count inside a test; the caller's count comes back afterwards."""
    before = torch.get_num_threads()
    yield torch.set_num_threads
    torch.set_num_threads(before)


def _texts(which: str) -> list[str]:
    from relags.datasets.vocab import classes160

    # before encoding on one thread, 1 vs 2 threads differed by up to 2.6e-7 here on "predicates" and
    # "classes160" (torch 2.13 CPU, MKL), not on "mixed": which shapes differ depends on the kernels
    return {"predicates": list(PREDICATES_3DSSG), "classes160": list(classes160()),
            "mixed": [*PREDICATES_3DSSG, "a wooden chair next to the window", "lamp"]}[which]  # fmt: skip


@pytest.mark.parametrize("which", ["predicates", "classes160", "mixed"])
def test_encodings_are_bit_equal_on_one_and_two_torch_threads_and_the_count_is_restored(minilm_model, threads, which):
    from relags.encoders import SentenceTransformerEncoder

    texts = _texts(which)
    out = {}
    for n in (1, 2):
        threads(n)
        out[n] = SentenceTransformerEncoder(minilm_model, "minilm").encode(texts)  # a fresh memo each time
        assert torch.get_num_threads() == n
    assert out[1].dtype == np.float32 and out[1].shape == (len(texts), 384)
    np.testing.assert_array_equal(out[1], out[2])


def test_predicate_cache_files_written_on_one_and_two_threads_hold_the_same_bytes(minilm_model, threads, tmp_path, monkeypatch):
    from relags.encoders import SentenceTransformerEncoder
    from relags.graph import vocab

    got = {}
    for n in (1, 2):
        threads(n)
        monkeypatch.setenv("RELAGS_CACHE", str(tmp_path / f"cache{n}"))
        monkeypatch.setattr(vocab, "_MEMO", {})
        got[n] = vocab.predicate_embeddings(SentenceTransformerEncoder(minilm_model, "minilm"))
    np.testing.assert_array_equal(got[1], got[2])
    files = {n: sorted((tmp_path / f"cache{n}").glob("predicates-minilm-*.npy")) for n in (1, 2)}
    assert [p.name for p in files[1]] == [p.name for p in files[2]] and len(files[1]) == 1
    assert files[1][0].read_bytes() == files[2][0].read_bytes()


def test_one_torch_thread_restores_the_count_when_the_block_raises(threads):
    from relags.encoders import one_torch_thread

    threads(2)
    with pytest.raises(RuntimeError), one_torch_thread():
        assert torch.get_num_threads() == 1
        raise RuntimeError("boom")
    assert torch.get_num_threads() == 2
