"""Inference of the relation graph transformer with onnxruntime.

A model is an ONNX file plus a ``model.json`` beside it (same stem) that records its node-feature
dimension, the encoders its node features and predicates come from, the output dimension Dr, the
predicate vocabulary, its training data and metrics. ``GraphModel.load()`` loads the model shipped
in ``relags/graph/weights/`` (see its MODEL_CARD.md). With ``precision="int8"`` (the default) it
runs the int8 copy beside the file (``model.int8.onnx``, :mod:`relags.graph.quantize`), made on
the fly in a temporary folder when it is missing.
"""

from __future__ import annotations

import functools
import json
import logging
import os
from pathlib import Path

import numpy as np

from relags.errors import InputError
from relags.graph.geometry import EDGE_DIM, NODE_DIM
from relags.graph.split_session import SplitSession

logger = logging.getLogger(__name__)

WEIGHTS_DIR = Path(__file__).resolve().parent / "weights"
SHIPPED_MODEL = WEIGHTS_DIR / "model.onnx"
TRAIN_HINT = "train one for your features with `relags train-gnn --dataset NAME --root DIR --out model.onnx`"


class ModelError(InputError):
    """A graph model that is missing, malformed, or does not fit the features it is given."""


def same_encoder(recorded: str, given: str) -> bool:
    """Whether encoder ``given`` is the ``recorded`` one: equal names, or ``recorded`` names a family
    without a weights digest (``"jina-embeddings-v3:text-matching:512"``) and ``given`` is of it.

    >>> same_encoder("jina-embeddings-v3:text-matching:512", "jina-embeddings-v3:text-matching:512@0a1b2c3d4e5f")
    True
    >>> same_encoder("jina-embeddings-v3:text-matching:512@0a1b2c3d4e5f", "jina-embeddings-v3:text-matching:512@ffffffffffff")
    False
    """
    return recorded == given or ("@" not in recorded and given.split("@", 1)[0] == recorded)


def model_digest(path: str | Path | None = None) -> str:
    """The sha256 recorded in a graph model's ``model.json`` (default: the shipped model), read
    without loading the network: the graph stage's cache key carries it, so replacing the model
    file re-runs the graph stage. ``"missing"`` when there is no readable metadata (loading then
    fails with its own message)."""
    p = Path(path) if path else SHIPPED_MODEL
    try:
        meta = json.loads(p.with_suffix(".json").read_text())
        return str(meta.get("sha256", "")) + ":" + str((meta.get("int8") or {}).get("sha256", ""))
    except (OSError, ValueError, AttributeError):
        return "missing"


class GraphModel:
    """An ONNX relation model with its metadata.

    Attributes:
        path: the ONNX file.
        meta: the ``model.json`` contents.
        node_dim: D expected for node features.
        rel_dim: Dr of the output embeddings.
        encoder: name of the predicate encoder whose space the output lives in.
        predicates: the predicate vocabulary the model was trained on.
        precision: ``"int8"`` (the session runs the int8 copy) or ``"fp32"``.
    """

    def __init__(self, path: Path, meta: dict, session, precision: str = "fp32"):
        self.path = path
        self.precision = precision
        self.meta = meta
        self._session = session
        self.node_dim = int(meta["node_feature_dim"])
        self.rel_dim = int(meta["rel_dim"])
        self.encoder = str(meta["predicate_encoder"])
        self.node_encoder = str(meta.get("node_feature_encoder", self.encoder))
        self.predicates = tuple(meta.get("predicates", ()))

    @classmethod
    def load(cls, path: str | Path | None = None, threads: int | None = None, precision: str = "int8") -> "GraphModel":
        """Load an ONNX model and its ``.json`` metadata (default: the shipped model).

        Args:
            path: the ``.onnx`` file; None = ``relags/graph/weights/model.onnx``.
            threads: onnxruntime intra-op threads (None = ``$OMP_NUM_THREADS``, else onnxruntime's
                default). On more than one, the graph runs cut at its scatter reductions, which
                run in torch (:class:`relags.graph.split_session.SplitSession`): the same bytes
                on any thread count.
            precision: ``"int8"`` (its int8 copy, :mod:`relags.graph.quantize`) or ``"fp32"``; a
                model whose ``model.json`` has ``int8.disabled`` (an imported one) always runs fp32.
        """
        from relags.graph.quantize import PRECISIONS

        if precision not in PRECISIONS:
            raise InputError(None, f"graph precision must be one of {PRECISIONS}, got {precision!r}")
        p = Path(path) if path else SHIPPED_MODEL
        if not p.is_file():
            raise ModelError(p, f"graph model not found; {TRAIN_HINT}")
        mp = p.with_suffix(".json")
        if not mp.is_file():
            raise ModelError(mp, "graph model metadata (model.json beside the .onnx) is missing")
        try:
            meta = json.loads(mp.read_text())
            for key in ("node_feature_dim", "rel_dim", "predicate_encoder"):
                meta[key]
        except (json.JSONDecodeError, KeyError, TypeError) as e:
            raise ModelError(mp, f"malformed graph model metadata ({type(e).__name__}: {e})") from None
        if precision == "int8" and (meta.get("int8") or {}).get("disabled"):
            logger.info("%s: %s", p, meta["int8"]["disabled"])
            precision = "fp32"
        sess = _int8_session(p, meta, threads) if precision == "int8" else _session(p, threads)
        return cls(p, meta, sess, precision)

    def check(self, node_dim: int, encoder_name: str | None = None, node_encoder_name: str | None = None) -> None:
        """Raise :class:`ModelError` unless the model fits node features of ``node_dim`` and the
        predicate encoder ``encoder_name`` (and the node-feature encoder, when given)."""
        if int(node_dim) != self.node_dim:
            raise ModelError(self.path, f"model expects {self.node_dim}-d node features but got {node_dim}-d; {TRAIN_HINT}")
        if encoder_name is not None and not same_encoder(self.encoder, encoder_name):
            raise ModelError(self.path, f"model was trained for predicate encoder {self.encoder!r}, not {encoder_name!r}; {TRAIN_HINT}")
        if node_encoder_name is not None and node_encoder_name != self.node_encoder:
            raise ModelError(self.path, f"model was trained on {self.node_encoder!r} node features, not {node_encoder_name!r}; {TRAIN_HINT}")

    def predict(self, node_feat: np.ndarray, node_geom: np.ndarray, edges: np.ndarray, edge_geom: np.ndarray) -> np.ndarray:
        """Relation embeddings of directed edges.

        Args:
            node_feat: (M, D) float32 node language features.
            node_geom: (M, 19) node descriptors.
            edges: (2, E) int64 (src, dst).
            edge_geom: (E, 19) edge descriptors.

        Returns:
            (E, Dr) float32 unit embeddings.
        """
        nf = np.ascontiguousarray(node_feat, np.float32)
        ng = np.ascontiguousarray(node_geom, np.float32)
        e = np.ascontiguousarray(edges, np.int64).reshape(2, -1)
        eg = np.ascontiguousarray(edge_geom, np.float32)
        m = nf.shape[0]
        if nf.ndim != 2:
            raise ValueError(f"expected node_feat (M, D), got {nf.shape}")
        self.check(nf.shape[1])
        if ng.shape != (m, NODE_DIM) or eg.shape != (e.shape[1], EDGE_DIM):
            raise ValueError(f"expected node_geom ({m}, {NODE_DIM}) and edge_geom ({e.shape[1]}, {EDGE_DIM}), got {ng.shape}, {eg.shape}")
        if e.shape[1] == 0:
            return np.zeros((0, self.rel_dim), np.float32)
        if e.min() < 0 or e.max() >= m:
            raise ValueError(f"edge index out of range for {m} nodes")
        if m < 2 or e.shape[1] < 2:
            # exported with M, E >= 2: add one zero node with a self-loop; it only feeds itself
            nf = np.vstack([nf, np.zeros((1, nf.shape[1]), np.float32)])
            ng = np.vstack([ng, np.zeros((1, NODE_DIM), np.float32)])
            e2 = np.hstack([e, np.array([[m], [m]], np.int64)])
            eg2 = np.vstack([eg, np.zeros((1, EDGE_DIM), np.float32)])
            return self._run(nf, ng, e2, eg2)[: e.shape[1]]
        return self._run(nf, ng, e, eg)

    def _run(self, nf, ng, e, eg) -> np.ndarray:
        return self._session.run(None, {"node_feat": nf, "node_geom": ng, "edge_index": e, "edge_geom": eg})[0]


@functools.cache
def _shared_arena() -> None:
    """Register one CPU arena allocator with onnxruntime's environment (once per process)."""
    import onnxruntime as ort

    info = ort.OrtMemoryInfo("Cpu", ort.OrtAllocatorType.ORT_ARENA_ALLOCATOR, 0, ort.OrtMemType.DEFAULT)
    ort.create_and_register_allocator(info, ort.OrtArenaCfg(0, -1, -1, -1))


def _session(p: Path, threads: int | None):
    import onnxruntime as ort

    n = threads or int(os.environ.get("OMP_NUM_THREADS", "0") or 0)  # 0: onnxruntime's default (the cores)

    def make(model):
        opts = ort.SessionOptions()
        if n:
            opts.intra_op_num_threads = n
        opts.log_severity_level = 3
        opts.add_session_config_entry("session.intra_op.allow_spinning", "0")  # shared CPUs: no busy-waiting
        if n != 1:  # the parts of a split graph share one arena (each would keep its own peak)
            _shared_arena()
            opts.add_session_config_entry("session.use_env_allocators", "1")
        return ort.InferenceSession(model, sess_options=opts, providers=["CPUExecutionProvider"])

    try:
        if n != 1:  # onnxruntime's scatter reductions race on more than one thread (relags.graph.split_session)
            try:
                return SplitSession(p, make)
            except NotImplementedError as e:
                logger.info("%s: %s; running it whole on one thread", p, e)
                n = 1
        return make(str(p))
    except Exception as e:  # onnxruntime and onnx raise their own exception types
        raise ModelError(p, f"cannot load ONNX model ({type(e).__name__}: {str(e).splitlines()[0][:200]})") from None


def _int8_session(p: Path, meta: dict, threads: int | None):
    """Session on ``p``'s int8 copy: the one beside it when ``model.json`` says it was made from
    this very fp32 file (``int8.source_sha256`` = ``sha256``), else one quantised now."""
    import tempfile

    from relags.graph.quantize import int8_path, quantize_model

    q = int8_path(p)
    made_from = (meta.get("int8") or {}).get("source_sha256")
    if q.is_file() and made_from is not None and made_from == meta.get("sha256"):
        return _session(q, threads)
    logger.info("%s has no int8 copy made from it beside it; quantising it now (relags.graph.quantize)", p)
    _session(p, threads)  # a clear ModelError for a broken file before quantising it
    with tempfile.TemporaryDirectory() as tmp:
        return _session(quantize_model(p, Path(tmp) / q.name), threads)
