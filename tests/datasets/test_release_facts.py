"""Facts of the real 3DSSG subset and ScanNet files (FORMATS.md, issue 16), each on a tree with the
release's structure: file names, key names, id types, split duplication, line endings."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from _release_trees import (
    FULL_RELEASE_PREDICATES, RIO_SCAN, split_entries, triple, write_instances_ascii, write_json_line, write_lines,
    write_scannet_labels_binary, write_scannet_tsv, write_subset,
)  # fmt: skip
from relags.datasets import get_adapter
from relags.datasets.base import SceneRef
from relags.datasets.vocab import classes160, predicates
from relags.errors import DatasetError
from test_adapters_real import model_tree

# --------------------------------------------------------------------------- 3DSSG subset

OBJECTS = {12: "floor", 3: "chair", 7: "table", 25: "cup", 4: "chair", 31: "wall"}
"""Instance ids as the release has them: 1-based, neither contiguous nor sorted."""

RELS = [
    triple(3, 12, "standing on"), triple(4, 12, "standing on"), triple(7, 12, "standing on"),
    triple(25, 7, "standing on"), triple(3, 7, "close by"), triple(4, 7, "close by"),
    triple(3, 4, "same as"), triple(4, 3, "same as"), triple(7, 31, "close by"),
    triple(25, 3, "higher than"), triple(31, 12, "attached to"),
]  # fmt: skip


def ssg_subset_tree(root, rels=RELS):
    """A 3RScan scan folder and the subset's files with the scan cut into several splits."""
    d = root / RIO_SCAN
    model_tree(d)
    ids = np.array(sorted(OBJECTS) * 3 + [0, 0, 0])
    xyz = np.column_stack([ids * 1.0, np.arange(len(ids)) % 3 * 0.1, np.zeros(len(ids))])
    write_instances_ascii(d / "labels.instances.annotated.v2.ply", xyz, ids)
    entries = split_entries(RIO_SCAN, OBJECTS, rels, per_split=3)
    write_subset(root, {RIO_SCAN: entries})
    return entries


def test_3dssg_subset_merges_every_split_entry_of_a_scan(tmp_path):
    entries = ssg_subset_tree(tmp_path)
    assert len(entries) == 4 and [e["split"] for e in entries] == [1, 2, 3, 4]
    assert all(isinstance(k, str) for e in entries for k in e["objects"])
    a = get_adapter("3dssg")
    inp = a.load_inputs(a.list_scenes(tmp_path, ["scene01"])[0])
    assert inp.gt["relationships"] == tmp_path / "3DSSG_subset" / "relationships_validation.json"
    assert "objects" not in inp.gt  # the subset has no objects.json: labels come from the split entries
    gt = a.load_3dssg_gt(inp)
    # every split's triples (the old reader kept split 1's three), as ints into the 27 predicates
    assert gt.relationships.values.tolist() == [r[:3] for r in RELS]
    assert sorted(gt.objects["id"]) == sorted(OBJECTS) and gt.objects["id"].dtype == np.int64
    cls = classes160()
    assert {int(i): cls[c] for i, c in zip(gt.objects["id"], gt.objects["class_index"])} == OBJECTS
    # the pairs annotated in later splits are no `none` pairs (unannotated pairs count as none)
    annotated = {(s, d) for s, d, _ in gt.relationships.values.tolist()}
    assert {(25, 3), (31, 12), (7, 31)} <= annotated


def test_3dssg_predicate_ids_are_decoded_only_with_the_27_names_beside_the_file(tmp_path):
    a = get_adapter("3dssg")
    ssg_subset_tree(tmp_path)
    sub = tmp_path / "3DSSG_subset"
    ref = SceneRef("3dssg", RIO_SCAN, tmp_path)
    txt = sub / "relationships.txt"
    assert txt.read_bytes().count(b"\n") == 26  # 27 names, no final newline (`wc -l` says 26)
    assert len(a.load_3dssg_gt(a.load_inputs(ref)).relationships) == len(RELS)
    # the 26-name alphabetical list without `none`: the ids do not index it
    write_lines(txt, sorted(n for n in predicates() if n != "none"))
    with pytest.raises(DatasetError, match=r"relationships\.txt: lists 26 predicates starting with 'attached to'"):
        a.load_3dssg_gt(a.load_inputs(ref))
    # the full release: relationships.json with its longer list beside it is refused, not decoded
    for f in sub.glob("relationships_*.json"):
        f.unlink()
    write_json_line(sub / "relationships.json", {"scans": split_entries(RIO_SCAN, OBJECTS, RELS, per_split=100)})
    write_lines(txt, FULL_RELEASE_PREDICATES)
    inp = a.load_inputs(ref)
    assert inp.gt["relationships"].name == "relationships.json"
    n_full = len(FULL_RELEASE_PREDICATES)
    with pytest.raises(DatasetError, match=rf"relationships\.txt: lists {n_full} predicates .* full release's ids differ") as e:
        a.load_3dssg_gt(inp)
    assert "\n" not in str(e.value)
    txt.unlink()
    with pytest.raises(DatasetError, match=r"relationships\.txt: not found beside relationships\.json"):
        a.load_3dssg_gt(inp)


def test_3dssg_a_triple_whose_name_disagrees_with_its_id_is_refused(tmp_path):
    bad = [[3, 12, 14, "standing on"]]  # 14 is 'attached to' in the subset's list
    ssg_subset_tree(tmp_path, bad)
    a = get_adapter("3dssg")
    with pytest.raises(DatasetError, match=r"predicate id 14 is 'attached to' in relationships\.txt but the triple names it 'standing on'"):
        a.load_3dssg_gt(a.load_inputs(SceneRef("3dssg", RIO_SCAN, tmp_path)))


def test_3dssg_a_scan_in_no_split_file_is_named(tmp_path):
    ssg_subset_tree(tmp_path)
    other = "531cff10-0021-28f6-8f94-80db8fdbbbee"
    model_tree(tmp_path / other)
    write_instances_ascii(tmp_path / other / "labels.instances.annotated.v2.ply", np.zeros((3, 3)), np.ones(3, int))
    with pytest.raises(DatasetError, match=rf"3DSSG_subset: scan {other} is in none of relationships_train\.json, relationships_validation\.json"):
        get_adapter("3dssg").load_inputs(SceneRef("3dssg", other, tmp_path))


# --------------------------------------------------------------------------- ScanNet raw category ids

TSV_ROWS = [
    (1, "wall", 1, "wall"), (2, "chair", 5, "chair"), (22, "books", 23, "books"), (22, "book", 23, "books"),
    (56, "trash can", 39, "otherfurniture"), (230, "ironing board", 39, "otherfurniture"), (3, "floor", 2, "floor"),
    (7, "table", 7, "table"), (97, "desk", 14, "desk"),
]  # fmt: skip
"""Rows of ``scannetv2-labels.combined.tsv`` (id, raw_category, nyu40id, nyu40class): ``id`` is not
unique (books / book are both 22)."""


def scannet_tree(root, label, tsv=True, rows=TSV_ROWS):
    scene = "scene0000_00"
    d = root / scene
    model_tree(d)
    xyz = np.column_stack([np.arange(len(label)) * 0.1, np.zeros(len(label)), np.zeros(len(label))])
    write_scannet_labels_binary(d / f"{scene}_vh_clean_2.labels.ply", xyz, np.asarray(label))
    if tsv:
        write_scannet_tsv(root / "scannetv2-labels.combined.tsv", rows)
    return SceneRef("scannet", scene, root)


def test_scannet_raw_category_ids_are_mapped_to_nyu40_through_the_tsv(tmp_path):
    raw = [0, 1, 2, 22, 56, 230, 3, 7, 97, 22, 0, 1]
    a = get_adapter("scannet")
    gt = a.load_scannet_gt(a.load_inputs(scannet_tree(tmp_path, raw)))
    assert gt.labels.tolist() == [0, 1, 5, 23, 39, 39, 2, 7, 14, 23, 0, 1]
    # v2 files (NYU40 ids, none above 40) are read as they are, with the tsv there or not
    (tmp_path / "scannetv2-labels.combined.tsv").unlink()
    nyu = [0, 1, 5, 23, 39, 40, 2]
    assert a.load_scannet_gt(a.load_inputs(scannet_tree(tmp_path / "v2", nyu, tsv=False))).labels.tolist() == nyu


def test_scannet_raw_category_ids_without_the_tsv_are_refused(tmp_path):
    a = get_adapter("scannet")
    inp = a.load_inputs(scannet_tree(tmp_path, [0, 1, 230], tsv=False))
    with pytest.raises(DatasetError, match=r"labels\.ply: .*label values up to 230 are raw ScanNet category ids.*scannetv2-labels\.combined\.tsv"):
        a.load_scannet_gt(inp)


def test_scannet_a_raw_id_the_tsv_maps_two_ways_or_not_at_all_is_refused(tmp_path):
    a = get_adapter("scannet")
    rows = [*TSV_ROWS, (22, "bookshelf books", 10, "bookshelf")]
    inp = a.load_inputs(scannet_tree(tmp_path, [1, 22, 56], rows=rows))
    with pytest.raises(DatasetError, match=r"combined\.tsv: raw category id 22 .* NYU40 ids 10, 23"):
        a.load_scannet_gt(inp)
    inp = a.load_inputs(scannet_tree(tmp_path / "b", [1, 57, 56]))
    with pytest.raises(DatasetError, match=r"combined\.tsv: raw category id 57 .* not in the file"):
        a.load_scannet_gt(inp)


def test_3dssg_a_pair_annotated_in_a_later_split_is_scored_with_its_predicate_not_none(tmp_path, monkeypatch):
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "eval"))
    from test_benchmarks import FakeEncoder, grid, gscene, outputs

    from relags.config import RunConfig
    from relags.eval import evaluate_scene
    from relags.eval.ssg import ssg_scores

    enc = FakeEncoder()
    monkeypatch.setattr("relags.eval.scene_data.encode", lambda name, texts: enc.encode(texts))
    chair, table = grid([0, 0, 0], [0.5, 0.5, 0.5]), grid([0.7, 0, 0], [1.5, 1, 0.8])  # 0.2 apart: `none` is no hit
    pts = np.vstack([chair, table])
    oid = np.r_[np.full(len(chair), 1), np.full(len(table), 2)]
    model_tree(tmp_path / RIO_SCAN)
    write_instances_ascii(tmp_path / RIO_SCAN / "labels.instances.annotated.v2.ply", pts, oid)
    entries = split_entries(RIO_SCAN, {1: "chair", 2: "table"}, [triple(1, 2, "left"), triple(2, 1, "right")], per_split=1)
    write_subset(tmp_path, {RIO_SCAN: entries})  # split 1: chair left table; split 2: table right chair
    a = get_adapter("3dssg")
    inputs = a.load_inputs(SceneRef("3dssg", RIO_SCAN, tmp_path))
    cls, pred = enc.encode(list(classes160())), enc.encode(list(predicates()))
    f = np.stack([cls[classes160().index("chair")], cls[classes160().index("table")]])
    edges = pd.DataFrame({"level": [3, 3], "src": [0, 1], "dst": [1, 0],
                          "embedding": [pred[predicates().index("left")], pred[predicates().index("right")]]})  # fmt: skip
    lab = np.r_[np.zeros(len(chair), int), np.ones(len(table), int)]
    out = outputs(gscene(pts), np.stack([lab, lab, lab]), [f, f, f], edges)
    s = ssg_scores(a.load_3dssg_gt(inputs), out, [f, f, f], edges, cls, pred, 0.5)
    assert s.pair_gt == [{predicates().index("left")}, {predicates().index("right")}]  # not {none} for split 2's pair
    m = evaluate_scene("3dssg", inputs, out, RunConfig())
    got = {(r.metric, r.k): r.value for r in m.itertuples() if r.task == "3dssg"}
    assert got[("predicate_recall", 3.0)] == 1.0 and got[("triplet_recall", 5.0)] == 1.0
    write_subset(tmp_path, {RIO_SCAN: entries[:1]})  # what keeping the first entry only did: split 2's pair is `none`
    s = ssg_scores(a.load_3dssg_gt(inputs), out, [f, f, f], edges, cls, pred, 0.5)
    assert s.pair_gt == [{predicates().index("left")}, {0}]
