"""3RScan / 3DSSG adapter (scene-graph benchmark on the RIO10 subset; layout in ``datasets/3dssg.yaml``).

Scenes are named by their 3RScan scan id; the authors' aliases ``scene01..scene10`` are accepted
by :func:`list_scenes` and resolved to scan ids.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np
import pandas as pd

from relags.datasets._layout import dataset_yaml, require_file, scene_paths, scene_refs
from relags.datasets.base import SceneInputs, SceneRef, safe_join
from relags.errors import DatasetError, InputError

NAME = "3dssg"


def _scan_list() -> dict[str, str]:
    return {str(k): str(v) for k, v in dataset_yaml(NAME)["scenes"].items()}


def list_scenes(root: str | Path, scenes: Sequence[str] | None = None) -> list[SceneRef]:
    """RIO10 scans present under ``root``, or the ``scenes`` named (scan ids or scene01..10 aliases)."""
    alias = _scan_list()
    req = None if scenes is None else [alias.get(s, s) for s in scenes]
    return scene_refs(NAME, Path(root), list(alias.values()), req, lambda n: n)


def _global_file(root: Path, name: str) -> Path:
    for p in (root / name, root / "3DSSG" / name):
        if p.is_file():
            return p
    raise DatasetError(root / name, f"3DSSG {name} not found (also looked in 3DSSG/)")


def load_inputs(ref: SceneRef) -> SceneInputs:
    """Paths of one scan; gt keys ``objects``, ``relationships``, ``instances``."""
    root = Path(ref.root)
    folder = safe_join(root, ref.name)
    inst = require_file(folder / "labels.instances.annotated.v2.ply", "3RScan instance labels")
    gt = {
        "objects": _global_file(root, "objects.json"),
        "relationships": _global_file(root, "relationships.json"),
        "instances": inst,
    }
    p = scene_paths(folder)
    return SceneInputs(ref, p["ply"], p["cameras"], p["language"], p["images"], gt)


@dataclass(frozen=True, eq=False)
class ThreeDSSGGT:
    """One scan's 3DSSG ground truth.

    Attributes:
        objects: DataFrame ``id`` (int), ``label`` (str), ``class_index`` (int into the 160
            classes, −1 when the label is not one of them).
        relationships: DataFrame ``src``, ``dst`` (object ids), ``predicate`` (int, 0 = none).
        points: (P, 3) float64 vertices of the instance mesh.
        object_ids: (P,) int64 ``objectId`` per vertex (0 = none).
    """

    objects: pd.DataFrame
    relationships: pd.DataFrame
    points: np.ndarray
    object_ids: np.ndarray


def _load_json(path: Path):
    try:
        return json.loads(Path(path).read_text(encoding="utf-8"))
    except OSError as e:
        raise DatasetError(path, f"cannot read: {e.strerror}") from None
    except ValueError as e:
        raise DatasetError(path, f"not valid JSON: {e}") from None


def _scan_entry(path: Path, data, scan: str, key: str) -> dict:
    if not isinstance(data, dict) or not isinstance(data.get("scans"), list):
        raise DatasetError(path, "expected an object with a 'scans' list")
    scans = [s for s in data["scans"] if isinstance(s, dict)]
    for s in scans:
        if s.get("scan") == scan:
            if not isinstance(s.get(key), list):
                raise DatasetError(path, f"scan {scan}: expected a {key!r} list")
            return s
    if len(scans) == 1 and isinstance(scans[0].get(key), list):
        return scans[0]
    raise DatasetError(path, f"scan {scan} not found")


def load_3dssg_gt(inputs: SceneInputs, n_predicates: int = 27) -> ThreeDSSGGT:
    """Read one scan's objects, relationships and instance-labelled vertices."""
    from relags.datasets.vocab import classes160
    from relags.io import read_points_ply

    scan = inputs.ref.name
    op, rp, ip = (Path(inputs.gt[k]) for k in ("objects", "relationships", "instances"))
    objs = _scan_entry(op, _load_json(op), scan, "objects")["objects"]
    rels = _scan_entry(rp, _load_json(rp), scan, "relationships")["relationships"]
    index = {c.lower(): i for i, c in enumerate(classes160())}
    rows = []
    for o in objs:
        try:
            oid, lab = int(o["id"]), str(o["label"])
        except (KeyError, TypeError, ValueError):
            raise DatasetError(op, f"scan {scan}: object entry without an integer 'id' and a 'label': {o!r}") from None
        rows.append((oid, lab, index.get(lab.strip().lower(), -1)))
    objects = pd.DataFrame(rows, columns=["id", "label", "class_index"])
    rr = []
    for r in rels:
        try:
            s, d, p = int(r[0]), int(r[1]), int(r[2])
        except (IndexError, TypeError, ValueError):
            msg = f"scan {scan}: relationship must be [subject, object, predicate_id, name], got {r!r}"
            raise DatasetError(rp, msg) from None
        if not 0 <= p < n_predicates:
            raise DatasetError(rp, f"scan {scan}: predicate id {p} outside 0..{n_predicates - 1}")
        rr.append((s, d, p))
    relationships = pd.DataFrame(rr, columns=["src", "dst", "predicate"], dtype=np.int64)
    try:
        pc = read_points_ply(ip)
    except InputError as e:
        raise DatasetError(ip, e.problem) from None
    if "objectId" not in pc.props:
        raise DatasetError(ip, "instance mesh has no vertex property 'objectId'")
    return ThreeDSSGGT(objects, relationships, pc.xyz, np.asarray(pc.props["objectId"], np.int64))
