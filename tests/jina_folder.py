"""A local sentence-transformers folder laid out like jina-embeddings-v3 (shared by the encoder and
import tests): a random 1024-d BERT behind a custom ``custom_st.Transformer`` module that needs the
task (declared with ``"kwargs": ["task"]`` in ``modules.json``, as Jina's is) and per-task prompts.
"""

from __future__ import annotations

import json
from pathlib import Path

import torch

CUSTOM_ST = '''
import torch
from sentence_transformers.base.modules.transformer import Transformer as _Base

TASKS = ("retrieval.query", "retrieval.passage", "separation", "classification", "text-matching")


class Transformer(_Base):
    """Test stand-in for Jina's custom module: needs ``task`` and shifts the states per task."""

    forward_kwargs = {"task"}

    def forward(self, features, task=None, **kwargs):
        if task not in TASKS:
            raise ValueError(f"task must be one of {TASKS}, got {task!r}")
        out = super().forward(features, **kwargs)
        shift = torch.linspace(-1.0, 1.0, out["token_embeddings"].shape[-1]) * (TASKS.index(task) + 1)
        out["token_embeddings"] = out["token_embeddings"] + shift
        return out
'''


def _vocab() -> list[str]:
    words = "a b c supported by standing on close left right represent the query for retrieving evidence documents :".split()
    return ["[PAD]", "[UNK]", "[CLS]", "[SEP]", "[MASK]", *sorted(set(words))]


def build_folder(root: Path) -> Path:
    """A Jina-shaped sentence-transformers folder with a random 1024-d BERT (seeded)."""
    from sentence_transformers import SentenceTransformer
    from sentence_transformers.base.modules.normalize import Normalize
    from sentence_transformers.base.modules.transformer import Transformer
    from sentence_transformers.sentence_transformer.modules.pooling import Pooling
    from transformers import BertConfig, BertModel, BertTokenizerFast

    hf = root / "hf"
    hf.mkdir(parents=True)
    (hf / "vocab.txt").write_text("\n".join(_vocab()) + "\n")
    BertTokenizerFast(vocab_file=str(hf / "vocab.txt")).save_pretrained(hf)
    torch.manual_seed(0)
    cfg = BertConfig(vocab_size=len(_vocab()), hidden_size=1024, num_hidden_layers=1, num_attention_heads=4,
                     intermediate_size=128, max_position_embeddings=64)  # fmt: skip
    BertModel(cfg).save_pretrained(hf)
    folder = root / "jina-embeddings-v3"
    st = SentenceTransformer(modules=[Transformer(str(hf)), Pooling(1024, "mean"), Normalize()], device="cpu")
    st.prompts = {"retrieval.query": "represent the query for retrieving evidence documents : ", "text-matching": ""}
    st.save(str(folder))
    mods = json.loads((folder / "modules.json").read_text())
    mods[0]["type"], mods[0]["kwargs"] = "custom_st.Transformer", ["task"]
    (folder / "modules.json").write_text(json.dumps(mods))
    (folder / "custom_st.py").write_text(CUSTOM_ST)
    return folder
