"""OpenCLIP text encoder from a local weights file (``open_clip:ViT-B-16:/path``), offline.

No real weights exist here: the tests write a random checkpoint with the key names and shapes of
OpenCLIP ViT-B-16 (the architecture of LangSplat's laion2b_s34b_b88k features; a plain state dict,
as ``open_clip_pytorch_model.bin`` holds it) and load it through the spec. The reference is a plain
float64 text transformer over that state dict (tests/reference/clip_text.py). open_clip itself cannot
be imported here (its import needs torchvision, which has no wheel for this CPU torch): the test that
compares with ``open_clip.create_model`` runs only where it can.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from reference.clip_text import VISUAL_SAMPLE, open_clip_text_shapes, random_state, text_embedding

torch = pytest.importorskip("torch")
pytest.importorskip("ftfy")

ROOT = Path(__file__).resolve().parents[2]
TEXTS = ["a wooden chair", "lamp", "the cup next to the laptop", "object", "things", "stuff", "texture", ""]


@pytest.fixture(scope="module")
def weights(tmp_path_factory):
    """(spec, state dict) of a random ViT-B-16 checkpoint saved as open_clip_pytorch_model.bin."""
    state = random_state({**open_clip_text_shapes(), **VISUAL_SAMPLE})
    path = tmp_path_factory.mktemp("openclip") / "open_clip_pytorch_model.bin"
    torch.save(state, path)
    return f"open_clip:ViT-B-16:{path}", state


@pytest.fixture(scope="module")
def encoder(weights):
    from relags.encoders.openclip import load_openclip

    return load_openclip(weights[0])


def _fresh(enc):
    """The same loaded model behind an empty memo."""
    from relags.encoders.openclip import OpenCLIPEncoder

    return OpenCLIPEncoder(enc._model, enc._tokenizer, enc.name, enc.dim)


def test_open_clip_tokenizer_ships_in_the_package_and_gives_clip_ids_offline():
    from relags.encoders.openclip import tokenizer

    ids = tokenizer()(["a photo of a cat"])
    assert ids.shape == (1, 77) and ids[0, :7].tolist() == [49406, 320, 1125, 539, 320, 2368, 49407]
    assert ids[0, 7:].eq(0).all()


def test_open_clip_architectures_are_read_from_the_package_configs_without_a_model():
    from relags.encoders import encoder_dim
    from relags.encoders.clip_keys import hf_config
    from relags.encoders.openclip import arch_config
    from relags.errors import InputError

    assert encoder_dim("open_clip:ViT-B-16:/x.bin") == 512 and encoder_dim("open_clip:ViT-L-14-336-quickgelu:/x.bin") == 768
    assert hf_config(arch_config("ViT-B-16")).hidden_act == "gelu"  # laion2b ViT-B-16: exact GELU
    assert hf_config(arch_config("ViT-L-14-336-quickgelu")).hidden_act == "quick_gelu"  # OpenAI's weights
    with pytest.raises(InputError, match="text tower this loader does not build"):
        arch_config("ViT-B-16-SigLIP")


def test_open_clip_spec_gives_512_d_unit_float32_vectors_and_counts_as_clip_like(encoder, weights):
    from relags.encoders import encoder_dim, family, get_encoder, is_clip_like

    v = encoder.encode(TEXTS)
    assert v.dtype == np.float32 and v.shape == (len(TEXTS), 512) and encoder.dim == 512
    np.testing.assert_allclose(np.linalg.norm(v, axis=1), 1.0, atol=1e-6)
    assert encoder.clip_like and is_clip_like(weights[0]) and encoder_dim(weights[0]) == 512
    assert family(encoder.name) == "open_clip:ViT-B-16" and len(encoder.name.split("@")[1]) == 12
    assert get_encoder(weights[0]).encode(["lamp"]).shape == (1, 512)
    assert encoder.encode([]).shape == (0, 512)


def test_open_clip_vectors_equal_the_float64_reference_tower_on_the_file_weights(encoder, weights):
    from relags.encoders.openclip import tokenizer

    tok = tokenizer()
    ref = np.stack([text_embedding(weights[1], [int(i) for i in tok([t])[0] if i], heads=8) for t in TEXTS[:4]])
    np.testing.assert_allclose(encoder.encode(TEXTS[:4]), ref, rtol=0, atol=1e-5)
    assert np.abs(ref[0] - ref[1]).max() > 1e-2  # different texts differ: the comparison can fail


def test_open_clip_vectors_do_not_depend_on_batch_composition_or_order(encoder):
    alone = np.stack([_fresh(encoder).encode([t])[0] for t in TEXTS])
    mixed = _fresh(encoder)
    mixed.encode(["zebra crossing", TEXTS[3]])
    np.testing.assert_array_equal(mixed.encode(TEXTS[::-1])[::-1], alone)
    np.testing.assert_array_equal(_fresh(encoder).encode(TEXTS + TEXTS[:2])[: len(TEXTS)], alone)
def test_open_clip_vectors_are_the_same_bits_in_another_process_with_two_threads_and_no_network(encoder, weights, tmp_path):
    out = tmp_path / "v.npy"
    code = (
        "import socket, sys, numpy as np, torch\n"
        "def refuse(*a, **k): raise OSError('network used')\n"
        "socket.socket.connect = refuse\n"  # a download attempt would fail the run
        "torch.set_num_threads(2)\n"
        "from relags.encoders import get_encoder\n"
        f"np.save(sys.argv[1], get_encoder({weights[0]!r}).encode({TEXTS!r}))\n"
    )
    env = {**os.environ, "PYTHONPATH": str(ROOT), "HF_HUB_OFFLINE": "1", "TRANSFORMERS_OFFLINE": "1"}
    r = subprocess.run([sys.executable, "-c", code, str(out)], env=env, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    np.testing.assert_array_equal(np.load(out), _fresh(encoder).encode(TEXTS))


def test_open_clip_checkpoint_of_another_architecture_is_one_line_naming_the_file(weights, tmp_path):
    from relags.encoders.openclip import load_openclip
    from relags.errors import InputError

    bad = tmp_path / "l14.bin"  # ViT-L-14 projects to 768
    torch.save({**weights[1], "text_projection": torch.zeros(512, 768)}, bad)
    with pytest.raises(InputError) as e:
        load_openclip(f"open_clip:ViT-B-16:{bad}")
    msg = str(e.value)
    assert str(bad) in msg and "not an OpenCLIP ViT-B-16 checkpoint" in msg and "(512, 768)" in msg and "\n" not in msg
    short = tmp_path / "short.bin"
    torch.save({k: v for k, v in weights[1].items() if "resblocks.11." not in k}, short)
    with pytest.raises(InputError, match=r"missing keys \['transformer.resblocks.11"):
        load_openclip(f"open_clip:ViT-B-16:{short}")
    with pytest.raises(InputError, match="not found"):
        load_openclip(f"open_clip:ViT-B-16:{tmp_path / 'missing.bin'}")
    with pytest.raises(InputError, match="unknown OpenCLIP architecture"):
        load_openclip(f"open_clip:ViT-Q-99:{bad}")
    with pytest.raises(InputError, match="expected 'open_clip:ARCH"):
        load_openclip("open_clip:ViT-B-16")


def test_open_clip_vectors_equal_open_clip_itself_where_it_imports(encoder, weights):
    try:
        import open_clip
    except Exception as e:  # no torchvision for this torch: open_clip's top-level import fails
        pytest.skip(f"open_clip does not import here ({type(e).__name__})")
    model = open_clip.create_model("ViT-B-16", pretrained=None, load_weights=False, pretrained_text=False).eval()
    open_clip.load_checkpoint(model, weights[0].split(":", 2)[2], strict=False)
    with torch.no_grad():
        ref = model.encode_text(open_clip.get_tokenizer("ViT-B-16")(TEXTS), normalize=True).numpy()
    np.testing.assert_allclose(encoder.encode(TEXTS), ref, rtol=0, atol=1e-5)
