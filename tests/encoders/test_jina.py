"""jina-embeddings-v3 loading path (``jina:/folder[:TASK[:DIM]]``), offline.

The real model cannot be built here: its weights are not available, and its model class is remote
code (``jinaai/xlm-roberta-flash-implementation``, an XLM-RoBERTa with task LoRA adapters) that is
not on this machine. What the tests build instead is a sentence-transformers folder laid out like
Jina's: a small random BERT with a 1024-d output (Jina v3's width), whose first module is a CUSTOM
class in ``custom_st.py`` inside the folder (loaded only with ``trust_remote_code``), declared in
``modules.json`` with ``"kwargs": ["task"]`` the way Jina's is, that refuses to run without a known
task and adds a task-specific offset to the token states (standing in for the LoRA adapter), plus
per-task prompts in ``config_sentence_transformers.json``. Exercised: offline folder loading with
remote code, the task reaching the model, the task prompt, truncation to 512 and renormalisation,
batch-of-one determinism, and the errors. Not exercised: Jina's own modelling code and weights.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("sentence_transformers")

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from jina_folder import build_folder  # noqa: E402

TEXTS = ["supported by", "standing on", "close by", "left", "a b c"]


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    return build_folder(tmp_path_factory.mktemp("jina"))


@pytest.fixture(scope="module")
def encoder(folder):
    from relags.encoders.jina import load_jina

    return load_jina(f"jina:{folder}")


def _reference(model, text: str, task: str, prompt: str, dim: int) -> np.ndarray:
    """sentence-transformers' own full-width vector for ``prompt + text`` with ``task``, cut to dim, renormalised."""
    v = model.encode([prompt + text], task=task, convert_to_numpy=True)[0][:dim].astype(np.float64)
    return v / np.linalg.norm(v)


def test_jina_spec_defaults_to_text_matching_truncated_to_512_unit_vectors(encoder):
    from relags.encoders import encoder_dim, family

    v = encoder.encode(TEXTS)
    assert v.dtype == np.float32 and v.shape == (len(TEXTS), 512) and encoder.dim == 512
    np.testing.assert_allclose(np.linalg.norm(v, axis=1), 1.0, atol=1e-6)
    assert family(encoder.name) == "jina-embeddings-v3:text-matching:512" and not encoder.clip_like
    assert encoder_dim(f"jina:{Path('/x')}") == 512 and encoder_dim("jina:/x:retrieval.query:256") == 256


def test_jina_vectors_are_the_models_task_output_cut_to_the_first_512_and_renormalised(encoder):
    ref = np.stack([_reference(encoder._model, t, "text-matching", "", 512) for t in TEXTS])
    np.testing.assert_allclose(encoder.encode(TEXTS), ref, rtol=0, atol=1e-6)


def test_jina_task_reaches_the_model_and_its_prompt_is_applied(encoder, folder):
    from relags.encoders.jina import load_jina

    q = load_jina(f"jina:{folder}:retrieval.query:512")
    prompt = "represent the query for retrieving evidence documents : "
    ref = np.stack([_reference(q._model, t, "retrieval.query", prompt, 512) for t in TEXTS])
    np.testing.assert_allclose(q.encode(TEXTS), ref, rtol=0, atol=1e-6)
    assert np.abs(q.encode(TEXTS) - encoder.encode(TEXTS)).max() > 1e-2
    with pytest.raises(ValueError, match="task must be one of"):  # the stand-in really needs the task
        encoder._model.encode(["left"])


def test_jina_vectors_do_not_depend_on_batch_composition_or_order(encoder):
    from relags.encoders.jina import JinaEncoder

    def fresh():
        return JinaEncoder(encoder._model, encoder.task, encoder.dim, encoder.name)

    alone = np.stack([fresh().encode([t])[0] for t in TEXTS])
    np.testing.assert_array_equal(fresh().encode(TEXTS[::-1])[::-1], alone)
    mixed = fresh()
    mixed.encode(["a b c supported by standing on close left right"])
    np.testing.assert_array_equal(mixed.encode(TEXTS), alone)


def test_jina_errors_are_one_line_naming_the_folder(folder, tmp_path):
    from relags.encoders.jina import load_jina, parse_spec
    from relags.errors import InputError

    with pytest.raises(InputError, match="truncation to 2048 dimensions asked, the model gives 1024"):
        load_jina(f"jina:{folder}:text-matching:2048")
    with pytest.raises(InputError) as e:
        load_jina(f"jina:{tmp_path}")
    assert str(tmp_path) in str(e.value) and "no modules.json" in str(e.value) and "\n" not in str(e.value)
    broken = tmp_path / "broken"
    broken.mkdir()
    (broken / "modules.json").write_text(json.dumps([{"idx": 0, "name": "0", "path": "", "type": "custom_st.Gone"}]))
    with pytest.raises(InputError, match="cannot load the Jina model offline") as e:
        load_jina(f"jina:{broken}")
    assert "\n" not in str(e.value)
    assert parse_spec("jina:/m/j:separation") == (Path("/m/j"), "separation", 512)
