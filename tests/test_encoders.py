"""Text encoders: a string's vector is a function of the string alone (same bits whatever torch's
thread count, the batch it came in, what was encoded before it, and which process encoded it)."""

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


def test_a_strings_vector_does_not_depend_on_its_batch_or_on_what_was_encoded_before(minilm_model):
    from relags.datasets.vocab import classes160
    from relags.encoders import SentenceTransformerEncoder

    preds, classes = list(PREDICATES_3DSSG), list(classes160())
    alone = np.stack([SentenceTransformerEncoder(minilm_model, "minilm").encode([t])[0] for t in preds])
    after_classes = SentenceTransformerEncoder(minilm_model, "minilm")
    after_classes.encode(classes[::-1])
    mixed = SentenceTransformerEncoder(minilm_model, "minilm").encode([*classes[:40], *preds[::-1], "a wooden chair"])
    np.testing.assert_array_equal(after_classes.encode(preds), alone)
    np.testing.assert_array_equal(mixed[40:67][::-1], alone)


_CHILD = """
import sys, numpy as np, torch
torch.set_num_threads(int(sys.argv[2]))
from relags.datasets.vocab import classes160
from relags.encoders import get_encoder
from relags.graph.vocab import predicate_embeddings
enc = get_encoder("minilm")
if sys.argv[3] == "classes-first":
    enc.encode(list(classes160()))
np.save(sys.argv[1], predicate_embeddings(enc), allow_pickle=False)
"""


def test_two_processes_with_different_histories_and_thread_counts_give_the_same_predicate_bits(tmp_path):
    import os
    import subprocess
    import sys

    env = {**os.environ, "HOME": str(tmp_path / "home")}
    runs = {}
    for threads_, history in ((1, "fresh"), (2, "classes-first")):
        out = tmp_path / f"{threads_}-{history}.npy"
        subprocess.run([sys.executable, "-c", _CHILD, str(out), str(threads_), history], check=True, env=env, timeout=300)
        runs[history] = np.load(out)
    assert runs["fresh"].shape == (27, 384)
    np.testing.assert_array_equal(runs["fresh"], runs["classes-first"])


def test_one_torch_thread_restores_the_count_when_the_block_raises(threads):
    from relags.encoders import one_torch_thread

    threads(2)
    with pytest.raises(RuntimeError), one_torch_thread():
        assert torch.get_num_threads() == 1
        raise RuntimeError("boom")
    assert torch.get_num_threads() == 2
