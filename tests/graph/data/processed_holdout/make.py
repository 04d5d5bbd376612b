"""Regenerate this folder: the shipped graph model's held-out graphs, as processed scenes give them.

    .venv/bin/python tests/graph/data/processed_holdout/make.py

Three tiny synthetic scenes of seed 1 (MODEL_CARD.md's held-out seed; the model was trained on
seeds 0, 2 and 3) go through load → prune → hierarchy → lift with the default config; each scene's
training-style graph (``flows.commands.train_gnn.processed_scans``, what ``relags train-gnn
--processed`` trains on: top-level clusters, their boxes and lifted features, relations through the
majority ground-truth instance) is written in the world frame with the scene's reference-view yaw,
so a model of either frame can read it (:func:`load`). Regenerate after a change to any stage up to lift.
"""

from __future__ import annotations

import json
import sys
import tempfile
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent


def load(frame: str) -> list:
    """The stored graphs as :class:`relags.graph.data.ScanGraph`, boxes in ``frame``."""
    from relags.graph.data import ScanGraph
    from relags.graph.frame import rotate_obbs
    from relags.graph.geometry import OBB

    out = []
    for f in sorted(HERE.glob("scene_*.npz")):
        z = np.load(f)
        meta = json.loads(f.with_suffix(".json").read_text())
        obbs = [OBB(c, R, h) for c, R, h in zip(z["center"], z["R"], z["half"])]
        if frame == "reference_view":
            obbs = rotate_obbs(obbs, float(meta["reference_yaw"]))
        out.append(ScanGraph(meta["name"], z["object_ids"], tuple(meta["labels"]), tuple(obbs), z["relations"], z["features"]))
    return out


def main() -> None:
    from flows.commands.train_gnn import processed_scans
    from relags.graph.frame import frame_yaw
    from relags.io import read_cameras
    from relags.synth import synthetic as S

    with tempfile.TemporaryDirectory() as tmp:
        root = S.generate_dataset(Path(tmp) / "seed1", n_scenes=3, size="tiny", seed=1)
        graphs = processed_scans(root, Path(tmp) / "out", "world")
        for ref, g in zip(S.list_scenes(root), graphs):
            np.savez_compressed(
                HERE / f"{ref.name}.npz",
                center=np.stack([o.center for o in g.obbs]), R=np.stack([o.R for o in g.obbs]),
                half=np.stack([o.half_extents for o in g.obbs]), object_ids=g.object_ids,
                relations=g.relations, features=g.features.astype(np.float32),
            )  # fmt: skip
            yaw = frame_yaw("reference_view", read_cameras(S.load_inputs(ref).cameras))
            meta = {"name": g.name, "labels": list(g.labels), "reference_yaw": yaw}
            (HERE / f"{ref.name}.json").write_text(json.dumps(meta, indent=1) + "\n")
            print(ref.name, len(g.labels), "clusters,", len(g.relations), "relations", file=sys.stderr)


if __name__ == "__main__":
    main()
