"""Text-encoding cost of the canonical scheme (every distinct string alone, on one torch thread)
against sentence-transformers' batched encoding (batches of 64, the process's threads), measured
in the same run on the 160 3DSSG classes + 27 predicates and on one synthetic scene's strings.

    .venv/bin/python benchmarks/encode.py
    .venv/bin/python benchmarks/encode.py --repeats 5

Batched vectors depend on the batch a string came in (padding changes the reduction order), which
is why relags does not use them; the script prints how far apart the two are, too.
"""

from __future__ import annotations

import argparse
import resource
import time

import numpy as np


def _batched(model, texts):
    from relags.encoders import unit_rows

    return unit_rows(model.encode(list(texts), batch_size=64, convert_to_numpy=True, show_progress_bar=False))


def _canonical(model, texts):
    from relags.encoders import SentenceTransformerEncoder

    return SentenceTransformerEncoder(model, "minilm").encode(list(texts))  # a fresh memo: every string encoded


def _median(fn, repeats: int) -> float:
    fn()  # warm-up
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return float(np.median(ts))


def scene_cost(root) -> dict[str, tuple[float, int]]:
    """Seconds spent inside the text encoder, and strings encoded, while one tiny synthetic scene
    runs end to end, with the canonical encoder and with a batched one patched in."""
    import tempfile
    from pathlib import Path

    from relags import encoders
    from relags.synth import synthetic
    from relags.pipeline import process_scene

    if root is None:
        root = Path(tempfile.mkdtemp(prefix="relags-encode-bench-")) / "tiny"
        synthetic.generate_dataset(root, n_scenes=1, size="tiny", seed=3)
    inputs = synthetic.load_inputs(synthetic.list_scenes(root)[0])
    cls = encoders.SentenceTransformerEncoder
    canonical = cls.encode
    out = {}
    for mode in ("batched", "canonical"):
        spent, count = [0.0], [0]

        def timed(self, texts, _mode=mode):
            t0 = time.perf_counter()
            todo = [t for t in dict.fromkeys(map(str, texts)) if t not in self._memo]
            if _mode == "batched" and todo:
                self._memo.update(zip(todo, _batched(self._model, todo)))
            res = canonical(self, texts)
            spent[0] += time.perf_counter() - t0
            count[0] += len(todo)
            return res

        encoders.get_encoder.cache_clear()
        cls.encode = timed
        try:
            process_scene(inputs, None, None)
        finally:
            cls.encode = canonical
        out[mode] = (spent[0], count[0])
    return out


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--root", default=None, help="a synthetic dataset root (default: generate one tiny scene)")
    args = ap.parse_args(argv)
    import torch

    from relags.datasets.vocab import classes160
    from relags.encoders import get_encoder
    from relags.graph.vocab import PREDICATES_3DSSG

    model = get_encoder("minilm")._model
    texts = [*classes160(), *PREDICATES_3DSSG]
    print(f"torch threads: {torch.get_num_threads()}")
    tb = _median(lambda: _batched(model, texts), args.repeats)
    tc = _median(lambda: _canonical(model, texts), args.repeats)
    diff = float(np.abs(_batched(model, texts) - _canonical(model, texts)).max())
    print(f"160 classes + 27 predicates: batched {tb * 1e3:.0f} ms, canonical {tc * 1e3:.0f} ms "
          f"({tc / tb:.2f}x), max |batched - canonical| {diff:.2e}")
    cost = scene_cost(args.root)
    (bt, bn), (ct, cn) = cost["batched"], cost["canonical"]
    print(f"one tiny synthetic scene end to end, time inside the encoder: batched {bt:.2f} s ({bn} strings), "
          f"canonical {ct:.2f} s ({cn} strings), {ct / max(bt, 1e-9):.2f}x")
    print(f"peak RSS {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.0f} MiB")


if __name__ == "__main__":
    main()
