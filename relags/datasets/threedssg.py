"""3RScan / 3DSSG adapter (scene-graph benchmark on the RIO10 subset; layout in ``datasets/3dssg.yaml``).

Scenes are named by their 3RScan scan id; the authors' aliases ``scene01..scene10`` are accepted
by :func:`list_scenes` and resolved to scan ids.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np
import pandas as pd

from relags.datasets._layout import dataset_yaml, require_file, scene_paths, scene_refs
from relags.datasets.base import SceneInputs, SceneRef, safe_join
from relags.errors import DatasetError, InputError
from relags.io._json import as_int, brief, load_json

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
    return load_json(path, DatasetError)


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


def _int_field(v) -> int | None:
    """An object id or predicate id: a JSON integer (or an integer-valued string, as 3DSSG
    writes ids) in the int64 range."""
    if isinstance(v, str):
        v = v.strip()
        if not v.lstrip("-").isdigit() or len(v) > 19:
            return None
        v = int(v)
    return as_int(v)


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
        oid = _int_field(o.get("id")) if isinstance(o, dict) else None
        lab = o.get("label") if isinstance(o, dict) else None
        if oid is None or not isinstance(lab, str):
            msg = f"scan {scan}: object entry without an integer 'id' and a 'label' string: {brief(o)}"
            raise DatasetError(op, msg)
        rows.append((oid, lab, index.get(lab.strip().lower(), -1)))
    objects = pd.DataFrame(rows, columns=["id", "label", "class_index"])
    objects = objects.astype({"id": np.int64, "class_index": np.int64})  # int64 also when there are no rows
    rr = []
    for r in rels:
        s, d, p = (_int_field(r[k]) for k in range(3)) if isinstance(r, list) and len(r) >= 3 else (None,) * 3
        if s is None or d is None or p is None:
            msg = f"scan {scan}: relationship must be [subject, object, predicate_id, name], got {brief(r)}"
            raise DatasetError(rp, msg)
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


def read_predicate_list(path: str | Path) -> tuple[str, ...]:
    """The lines of a 3DSSG ``relationships.txt`` (no trailing newline in the real file; CRLF accepted)."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as e:
        raise DatasetError(p, f"cannot read the predicate list: {getattr(e, 'strerror', None) or type(e).__name__}") from None
    names = tuple(ln.strip() for ln in text.splitlines())
    if not names or any(not n for n in names):
        raise DatasetError(p, "predicate list is empty or has blank lines")
    return names


def read_relationships(path: str | Path, scan: str | None = None) -> pd.DataFrame:
    """One scan's triples from a 3DSSG relationships file, ids decoded with the ``relationships.txt`` beside it.

    Every entry of the scan is merged (the subset lists a scan once per ``split``); with ``scan``
    None the file must hold one scan. Each triple's name must be the line its id points at.

    Returns:
        DataFrame ``src``, ``dst`` (int64 object ids), ``predicate`` (int64, 0-based line of
        ``relationships.txt``), ``name`` (str).
    """
    p = Path(path)
    names = read_predicate_list(p.with_name("relationships.txt"))
    data = _load_json(p)
    if not isinstance(data, dict) or not isinstance(data.get("scans"), list):
        raise DatasetError(p, "expected an object with a 'scans' list")
    entries = [s for s in data["scans"] if isinstance(s, dict) and (scan is None or s.get("scan") == scan)]
    if not entries or (scan is None and len({str(s.get("scan")) for s in entries}) != 1):
        raise DatasetError(p, f"scan {scan} not found" if scan is not None else "expected exactly one scan (pass scan=)")
    rows = []
    for e in entries:
        if not isinstance(e.get("relationships"), list):
            raise DatasetError(p, f"scan {e.get('scan')}: expected a 'relationships' list")
        for r in e["relationships"]:
            s, d, k = (_int_field(r[j]) for j in range(3)) if isinstance(r, list) and len(r) == 4 else (None,) * 3
            if s is None or d is None or k is None or not isinstance(r[3], str):
                raise DatasetError(p, f"relationship must be [subject, object, predicate_id, name], got {brief(r)}")
            if not 0 <= k < len(names) or names[k] != r[3].strip():
                raise DatasetError(p, f"predicate id {k} is not {r[3]!r} in relationships.txt ({len(names)} lines)")
            rows.append((s, d, k, names[k]))
    df = pd.DataFrame(rows, columns=["src", "dst", "predicate", "name"])
    return df.astype({"src": np.int64, "dst": np.int64, "predicate": np.int64, "name": object})
