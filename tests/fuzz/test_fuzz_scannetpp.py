"""Fuzz: the ScanNet++ relation-query CSV and its label files (per-query ``.txt`` / ``.npy``,
or one (Q, N) ``.npy`` matrix)."""

from __future__ import annotations

import io

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from _fuzz_harness import WEIRD_TOKENS, byte_mutation, check, fuzz_settings, npy_header_edit, token_mutation
from relags.datasets.base import SceneInputs, SceneRef
from relags.datasets.scannetpp import RelationQuery, load_queries
from relags.errors import DatasetError

FMT = "scannetpp_csv"
N = 8
CSV_FOLDER = ("scene,query_id,subject,predicate,object\n"
              "0a5c013435,q1,chair,next to,table\n"
              '0a5c013435,q2,"lamp, tall",standing on,floor\n'
              "other_scene,q9,cup,on,table\n")  # fmt: skip
CSV_MATRIX = ("id,subject,predicate,object,subject_id,object_id,disambiguates\n"
              "0,chair,next to,table,1,2,\n1,lamp,on,floor,3,4,yes\n")  # fmt: skip
LABELS_TXT = "\n".join(str(v) for v in [0, 1, 1, 2, 0, 0, 2, 0]) + "\n"


def _npy(a) -> bytes:
    b = io.BytesIO()
    np.save(b, a)
    return b.getvalue()


LABELS_NPY = _npy(np.array([0, 0, 1, 1, 2, 2, 0, 0], np.uint8))
MATRIX_NPY = _npy(np.array([[0, 1, 2, 0, 0, 0, 0, 0], [2, 2, 0, 1, 0, 0, 0, 0]], np.uint8))


@pytest.fixture(scope="module")
def root(tmp_path_factory):
    return tmp_path_factory.mktemp("fuzz_scannetpp")


def _layout(root, csv: bytes, q1: bytes, q2: bytes, matrix: bytes):
    (root / "relation_labels" / "0a5c013435").mkdir(parents=True, exist_ok=True)
    (root / "relation_queries.csv").write_bytes(csv)
    (root / "relation_labels" / "0a5c013435" / "q1.txt").write_bytes(q1)
    (root / "relation_labels" / "0a5c013435" / "q2.npy").write_bytes(q2)
    (root / "query_labels.npy").write_bytes(matrix)


def run(root, mode: str, csv: bytes, q1: bytes = LABELS_TXT.encode(), q2: bytes = LABELS_NPY, matrix: bytes = MATRIX_NPY):
    _layout(root, csv, q1, q2, matrix)
    labels = root / ("query_labels.npy" if mode == "matrix" else "relation_labels/0a5c013435")
    inputs = SceneInputs(SceneRef("scannetpp", "0a5c013435", root), root, root, None, None,
                         {"queries": root / "relation_queries.csv", "query_labels": labels})  # fmt: skip
    d = root / "relation_labels" / "0a5c013435"
    labels = [root / "query_labels.npy"] if mode == "matrix" else [d / "q1.txt", d / "q2.npy"]
    files = [root / "relation_queries.csv", *labels]
    out = check(FMT, lambda: load_queries(inputs, N), files, named=[*files, d])  # or a label file the CSV names
    if isinstance(out, Exception):
        assert isinstance(out, DatasetError), repr(out)
    else:
        for q in out:
            assert isinstance(q, RelationQuery)
            assert all(isinstance(getattr(q, k), str) for k in ("query_id", "subject", "predicate", "object"))
            assert q.labels.dtype == np.int64 and q.labels.shape == (N,)
    return out


def test_seeds_load(root):
    assert [q.query_id for q in run(root, "folder", CSV_FOLDER.encode())] == ["q1", "q2"]
    assert [q.subject for q in run(root, "matrix", CSV_MATRIX.encode())] == ["chair", "lamp"]


@st.composite
def csv_mutation(draw, text: str) -> bytes:
    """Field-level edits (weird values, dropped / added fields and columns, quotes, NUL, a field
    past csv's size limit), then optionally byte edits."""
    rows = [ln.split(",") for ln in text.rstrip("\n").split("\n")]
    for _ in range(draw(st.integers(1, 3))):
        i = draw(st.integers(0, len(rows) - 1))
        j = draw(st.integers(0, len(rows[i]) - 1))
        op = draw(st.sampled_from(["weird", "drop", "add", "quote", "nul", "long", "delrow", "duprow"]))
        if op == "weird":
            rows[i][j] = draw(st.sampled_from(WEIRD_TOKENS + ["id", "query_id", "scene", "0a5c013435"]))
        elif op == "drop":
            del rows[i][j]
        elif op == "add":
            rows[i].insert(j, draw(st.sampled_from(["x", "", "query_id", "label_file", "../../x.txt", "q1.txt"])))
        elif op == "quote":
            rows[i][j] = '"' + rows[i][j]
        elif op == "nul":
            rows[i][j] += "\x00"
        elif op == "long":
            rows[i][j] = "a" * 140000
        elif op == "delrow" and len(rows) > 1:
            del rows[i]
        elif op == "duprow":
            rows.insert(i, list(rows[i]))
    data = ("\n".join(",".join(r) for r in rows) + "\n").encode("utf-8", "surrogatepass")
    if draw(st.booleans()):
        data = draw(byte_mutation(data))
    return data


@fuzz_settings()
@given(st.sampled_from(["folder", "matrix"]), st.data())
def test_csv_mutations(root, mode, data):
    run(root, mode, data.draw(csv_mutation(CSV_FOLDER if mode == "folder" else CSV_MATRIX)))


@fuzz_settings()
@given(st.sampled_from(["q1.txt", "q2.npy", "matrix"]), st.data())
def test_label_file_mutations(root, which, data):
    if which == "q1.txt":
        text = st.builds(lambda s: s.encode("utf-8", "surrogatepass"), token_mutation(LABELS_TXT))
        run(root, "folder", CSV_FOLDER.encode(), q1=data.draw(text | byte_mutation(LABELS_TXT.encode())))
    elif which == "q2.npy":
        q2 = data.draw(npy_header_edit(LABELS_NPY, ["(8,)", "(2, 4)"]) | byte_mutation(LABELS_NPY))
        run(root, "folder", CSV_FOLDER.encode(), q2=q2)
    else:
        m = data.draw(npy_header_edit(MATRIX_NPY, ["(2, 8)", "(8, 2)"]) | byte_mutation(MATRIX_NPY))
        run(root, "matrix", CSV_MATRIX.encode(), matrix=m)
