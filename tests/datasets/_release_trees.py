"""Files with the structure of the public releases (FORMATS.md), written by the tests.

Real key names, id types, file names, split duplication and line endings; the content is small
and synthetic.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from relags.datasets.vocab import classes160, predicates

RIO_SCAN = "c92fb592-f771-2064-8446-c2605c0202e9"
"""scene01 of the RIO10 subset (``datasets/3dssg.yaml``)."""

FULL_RELEASE_PREDICATES = (
    "none", "supported by", "attached to", "standing on", "lying on", "hanging on", "connected to",
    "leaning against", "part of", "belonging to", "build in", "standing in", "cover", "lying in",
    "hanging in", "spatial proximity", "inside", "left", "right", "front", "behind", "close by",
    "bigger than", "smaller than", "higher than", "lower than", "same symmetry as", "same as",
    "same texture", "same color", "same object type", "same state", "same material", "more comfortable than",
    "messier than", "cleaner than", "fuller than", "more closed", "more open", "brighter than", "darker than",
)  # fmt: skip
"""A longer list standing for the full 3DSSG release's (not its exact names): more than 27 names, so
the same ids mean other predicates than in the subset."""


def write_lines(path: Path, lines, newline: str = "\n", final: bool = False) -> Path:
    """A name list as 3DSSG ships it: no final newline unless ``final``."""
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes((newline.join(lines) + (newline if final else "")).encode())
    return path


def write_json_line(path: Path, obj) -> Path:
    """JSON on one line without a final newline (the subset's formatting)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(json.dumps(obj).encode())
    return path


def triple(s: int, o: int, name: str) -> list:
    """``[subject:int, object:int, predicate_id:int, predicate_name:str]`` (id into the 27)."""
    return [s, o, predicates().index(name), name]


def split_entries(scan: str, objects: dict[int, str], rels: list[list], per_split: int = 3) -> list[dict]:
    """The scan cut into sub-graphs as the subset does: one entry per split (``split`` 1, 2, ...),
    each with the objects its relationships touch (string keys) and its own relationships."""
    out = []
    for k in range(0, max(len(rels), 1), per_split):
        part = rels[k : k + per_split]
        ids = sorted({r[0] for r in part} | {r[1] for r in part}, key=str)  # string order, as the release
        out.append({"split": len(out) + 1, "objects": {str(i): objects[i] for i in ids},
                    "relationships": part, "scan": scan})  # fmt: skip
    return out


def write_subset(root: Path, scans: dict[str, list[dict]], split: str = "validation", other: dict | None = None) -> Path:
    """``root/3DSSG_subset/``: ``relationships_<split>.json`` holding ``scans`` (scan -> entries),
    ``relationships_train.json`` (``other`` or one unrelated scan), ``relationships.txt``, ``classes.txt``."""
    d = root / "3DSSG_subset"
    entries = [e for es in scans.values() for e in es]
    write_json_line(d / f"relationships_{split}.json", {"scans": entries})
    if split != "train":
        filler = other or {"scans": split_entries("0cac7578-8d6f-2d13-8c2d-bfa7a04f8af3", {1: "floor", 2: "chair"},
                                                  [triple(2, 1, "standing on")])}  # fmt: skip
        write_json_line(d / "relationships_train.json", filler)
    write_lines(d / "relationships.txt", predicates())
    write_lines(d / "classes.txt", classes160())
    return d


def write_instances_ascii(path: Path, xyz: np.ndarray, object_ids: np.ndarray, face_type: str = "uint") -> Path:
    """``labels.instances.annotated.v2.ply``: ASCII, ``x y z`` float, ``red green blue`` uchar,
    ``objectId globalId`` ushort, ``NYU40 Eigen13 RIO27`` uchar, then faces (``list uchar uint``)."""
    n = len(xyz)
    head = ["ply", "format ascii 1.0", f"element vertex {n}"]
    head += [f"property float {c}" for c in "xyz"] + [f"property uchar {c}" for c in ("red", "green", "blue")]
    head += ["property ushort objectId", "property ushort globalId"]
    head += [f"property uchar {c}" for c in ("NYU40", "Eigen13", "RIO27")]
    n_faces = n // 3
    head += [f"element face {n_faces}", f"property list uchar {face_type} vertex_indices", "end_header"]
    rows = [f"{x:.6f} {y:.6f} {z:.6f} 128 128 128 {o} {o} {min(o, 40)} {min(o, 13)} {min(o, 27)}"
            for (x, y, z), o in zip(np.asarray(xyz, float), np.asarray(object_ids, int))]  # fmt: skip
    faces = [f"3 {3 * i} {3 * i + 1} {3 * i + 2}" for i in range(n_faces)]
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(head + rows + faces) + "\n", encoding="ascii")
    return path


def write_scannet_labels_binary(path: Path, xyz: np.ndarray, label: np.ndarray) -> Path:
    """``<scene>_vh_clean_2.labels.ply``: binary little endian, ``x y z`` float, ``red green blue
    alpha`` uchar, ``label`` ushort, then faces (``list uchar int``)."""
    n = len(xyz)
    v = np.zeros(n, [("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("red", "u1"), ("green", "u1"), ("blue", "u1"),
                     ("alpha", "u1"), ("label", "<u2")])  # fmt: skip
    v["x"], v["y"], v["z"] = np.asarray(xyz, np.float32).T
    v["red"], v["alpha"], v["label"] = 200, 255, np.asarray(label, np.uint16)
    n_faces = n // 3
    f = np.zeros(n_faces, [("n", "u1"), ("i", "<i4", (3,))])
    f["n"], f["i"] = 3, np.arange(3 * n_faces, dtype=np.int32).reshape(-1, 3)
    head = ["ply", "format binary_little_endian 1.0", "comment VCGLIB generated", f"element vertex {n}"]
    head += [f"property float {c}" for c in "xyz"] + [f"property uchar {c}" for c in ("red", "green", "blue", "alpha")]
    head += ["property ushort label", f"element face {n_faces}", "property list uchar int vertex_indices", "end_header"]
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(("\n".join(head) + "\n").encode() + v.tobytes() + f.tobytes())
    return path


SCANNET_TSV_HEADER = ("id", "raw_category", "category", "count", "nyu40id", "eigen13id", "nyuClass", "nyu40class",
                      "eigen13class", "ModelNet40", "ModelNet10", "ShapeNetCore55", "synsetoffset", "wnsynsetid",
                      "wnsynsetkey", "mpcat40", "mpcat40index")  # fmt: skip


def write_scannet_tsv(path: Path, rows: list[tuple[int, str, int, str]], newline: str = "\r\n") -> Path:
    """``scannetv2-labels.combined.tsv`` with the real header; ``rows`` = (id, raw_category,
    nyu40id, nyu40class); other columns filled as the real file does (empty where unknown)."""
    lines = ["\t".join(SCANNET_TSV_HEADER)]
    for i, raw, nyu, nyu_name in rows:
        cells = [str(i), raw, raw, "10", str(nyu), "0", nyu_name, nyu_name, "", "", "", "", "", "", "", nyu_name, str(nyu)]
        lines.append("\t".join(cells))
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes((newline.join(lines) + newline).encode())
    return path
