"""The real-layout adapters on small fixture trees written in each dataset's own layout."""

import json

import numpy as np
import pytest

from relags.datasets import get_adapter
from relags.datasets.base import SceneRef
from relags.datasets.vocab import predicates
from relags.errors import DatasetError
from relags.io import PointCloud, write_points_ply


def model_tree(folder, iteration=30000):
    """A scene folder with a (tiny, content-irrelevant) trained model and cameras in the synthetic layout."""
    ply = folder / "model" / "point_cloud" / f"iteration_{iteration}" / "point_cloud.ply"
    ply.parent.mkdir(parents=True)
    ply.write_bytes(b"ply\n")
    (folder / "model" / "cameras.json").write_text("[]")
    (folder / "source" / "language_features").mkdir(parents=True)
    (folder / "source" / "images").mkdir(parents=True)
    return ply


def labelled_ply(path, xyz, **props):
    path.parent.mkdir(parents=True, exist_ok=True)
    write_points_ply(path, PointCloud(np.asarray(xyz, np.float64), None, {k: np.asarray(v) for k, v in props.items()}))


# --------------------------------------------------------------------------- ScanNet


def test_scannet_adapter_reads_the_labelled_mesh_and_the_highest_iteration(tmp_path):
    a = get_adapter("scannet")
    d = tmp_path / "scene0000_00"
    model_tree(d, 7000)
    (d / "model" / "point_cloud" / "iteration_30000").mkdir()
    (d / "model" / "point_cloud" / "iteration_30000" / "point_cloud.ply").write_bytes(b"ply\n")
    labelled_ply(d / "scene0000_00_vh_clean_2.labels.ply", [[0, 0, 0], [1, 0, 0]], label=np.array([1, 40], np.uint16))
    refs = a.list_scenes(tmp_path)
    assert [r.name for r in refs] == ["scene0000_00"]  # only the present benchmark scene
    inp = a.load_inputs(refs[0])
    assert inp.ply == d / "model" / "point_cloud" / "iteration_30000" / "point_cloud.ply"
    assert inp.cameras.name == "cameras.json" and inp.language.name == "language_features"
    gt = a.load_scannet_gt(inp)
    assert gt.labels.tolist() == [1, 40] and gt.points.shape == (2, 3)
    ids, names = a.subset_classes("in10")
    assert len(ids) == 10 and "shower curtain" not in names and names[0] == "wall"
    ids19, names19 = a.subset_classes("in19")
    assert len(ids19) == 19 and "shower curtain" in names19


def test_scannet_adapter_names_the_missing_labelled_mesh(tmp_path):
    a = get_adapter("scannet")
    model_tree(tmp_path / "scene0062_00")
    with pytest.raises(DatasetError, match=r"scene0062_00_vh_clean_2\.labels\.ply: ScanNet labelled mesh not found"):
        a.load_inputs(SceneRef("scannet", "scene0062_00", tmp_path))


def test_scannet_adapter_rejects_an_absent_root_and_a_missing_scene(tmp_path):
    a = get_adapter("scannet")
    with pytest.raises(DatasetError, match="root not found"):
        a.list_scenes(tmp_path / "nope")
    with pytest.raises(DatasetError, match="none of the 10"):
        a.list_scenes(tmp_path)
    with pytest.raises(DatasetError, match="scene 'scene9999_00' not found"):
        a.list_scenes(tmp_path, ["scene9999_00"])
    with pytest.raises(DatasetError, match="escapes"):
        a.list_scenes(tmp_path, ["../x"])


def test_scannet_adapter_says_which_folder_lacks_a_trained_model(tmp_path):
    a = get_adapter("scannet")
    d = tmp_path / "scene0000_00"
    labelled_ply(d / "scene0000_00_vh_clean_2.labels.ply", [[0, 0, 0]], label=np.array([1], np.uint16))
    with pytest.raises(DatasetError, match="no trained Gaussians"):
        a.load_inputs(SceneRef("scannet", "scene0000_00", tmp_path))


# --------------------------------------------------------------------------- 3DSSG

SCAN = "c92fb592-f771-2064-8446-c2605c0202e9"


def ssg_tree(root, relationships=None):
    d = root / SCAN
    model_tree(d)
    labelled_ply(
        d / "labels.instances.annotated.v2.ply",
        [[0, 0, 0], [0.1, 0, 0], [2, 0, 0], [5, 5, 5]],
        objectId=np.array([1, 1, 2, 0], np.uint16),
        globalId=np.array([3, 3, 4, 0], np.uint16),
    )
    labels = [{"id": "1", "label": "Chair"}, {"id": "2", "label": "table"}, {"id": "3", "label": "not a class"}]
    objs = {"scans": [{"scan": SCAN, "objects": labels}]}
    rels = relationships or {"scans": [{"scan": SCAN, "relationships": [[1, 2, 15, "standing on"], [2, 1, 0, "none"]]}]}
    (root / "3DSSG").mkdir()
    (root / "3DSSG" / "objects.json").write_text(json.dumps(objs))
    (root / "relationships.json").write_text(json.dumps(rels))
    (root / "relationships.txt").write_text("\n".join(predicates()))


def test_3dssg_adapter_resolves_rio10_aliases_and_reads_objects_relations_and_instances(tmp_path):
    a = get_adapter("3dssg")
    ssg_tree(tmp_path)
    assert [r.name for r in a.list_scenes(tmp_path)] == [SCAN]
    assert [r.name for r in a.list_scenes(tmp_path, ["scene01"])] == [SCAN]
    inp = a.load_inputs(a.list_scenes(tmp_path)[0])
    assert inp.gt["objects"].parent.name == "3DSSG" and inp.gt["relationships"].parent == tmp_path
    gt = a.load_3dssg_gt(inp)
    from relags.datasets.vocab import classes160

    cls = classes160()
    assert gt.objects["id"].tolist() == [1, 2, 3]
    assert cls[gt.objects["class_index"][0]] == "chair" and gt.objects["class_index"][2] == -1
    assert gt.relationships.values.tolist() == [[1, 2, 15], [2, 1, 0]]
    assert gt.object_ids.tolist() == [1, 1, 2, 0] and gt.points.shape == (4, 3)


def test_3dssg_adapter_names_malformed_relationships(tmp_path):
    a = get_adapter("3dssg")
    ssg_tree(tmp_path, {"scans": [{"scan": SCAN, "relationships": [[1, 2, 99, "??"]]}]})
    inp = a.load_inputs(SceneRef("3dssg", SCAN, tmp_path))
    with pytest.raises(DatasetError, match=r"relationships\.json: scan .* predicate id 99 outside 0\.\.26 of relationships\.txt"):
        a.load_3dssg_gt(inp)
    (tmp_path / "relationships.json").write_text("{not json")
    with pytest.raises(DatasetError, match=r"relationships\.json: not valid JSON"):
        a.load_3dssg_gt(inp)


def test_3dssg_adapter_names_the_missing_global_files(tmp_path):
    a = get_adapter("3dssg")
    ssg_tree(tmp_path)
    (tmp_path / "relationships.json").unlink()
    with pytest.raises(DatasetError, match=r"relationships_validation\.json: 3DSSG relationship files not found"):
        a.load_inputs(SceneRef("3dssg", SCAN, tmp_path))


# --------------------------------------------------------------------------- LERF-OVS


def lerf_tree(root, frame=None):
    model_tree(root / "ramen")
    lab = root / "label" / "ramen"
    lab.mkdir(parents=True)
    frame = frame or {
        "info": {"name": "frame_00006.jpg", "width": 8, "height": 6},
        "objects": [
            {"category": "egg", "bbox": [1, 1, 3, 3], "segmentation": [[1, 1], [3, 1], [3, 3], [1, 3]]},
            {"category": "bowl", "bbox": [0, 0, 7, 5], "segmentation": [[0, 0], [7, 0], [7, 5]]},
        ],
    }
    (lab / "frame_00006.json").write_text(json.dumps(frame))
    (lab / "frame_00006.jpg").write_bytes(b"")


def test_lerf_adapter_reads_labelme_frames_and_the_part_queries(tmp_path):
    a = get_adapter("lerf")
    lerf_tree(tmp_path)
    refs = a.list_scenes(tmp_path)
    assert [r.name for r in refs] == ["ramen"]
    inp = a.load_inputs(refs[0])
    frames = a.load_lerf_frames(inp)
    assert len(frames) == 1 and frames[0].name == "frame_00006" and (frames[0].width, frames[0].height) == (8, 6)
    assert frames[0].categories == ("bowl", "egg")
    assert "egg" in a.part_queries("ramen") and "bowl" not in a.part_queries("ramen")


def test_lerf_adapter_names_a_malformed_frame(tmp_path):
    a = get_adapter("lerf")
    bad = {"info": {"width": 8, "height": 6}, "objects": [{"category": "egg", "segmentation": [[1, "x"]]}]}
    lerf_tree(tmp_path, bad)
    inp = a.load_inputs(SceneRef("lerf", "ramen", tmp_path))
    with pytest.raises(DatasetError, match=r"frame_00006\.json: object 0: segmentation must be"):
        a.load_lerf_frames(inp)


def test_lerf_adapter_needs_the_label_folder(tmp_path):
    a = get_adapter("lerf")
    model_tree(tmp_path / "teatime")
    with pytest.raises(DatasetError, match=r"label/teatime: no LERF-OVS label frames"):
        a.load_inputs(SceneRef("lerf", "teatime", tmp_path))


# --------------------------------------------------------------------------- ScanNet++


def pp_tree(root, labels_ok=True):
    scene = "25f3b7a318"
    model_tree(root / scene)
    labelled_ply(root / scene / "scans" / "mesh_aligned_0.05.ply", np.zeros((4, 3)))
    (root / "relation_queries.csv").write_text(
        "query_id,scene,subject,predicate,object\nq1,25f3b7a318,cup,standing on,table\nq9,7b6477cb95,a,b,c\n"
    )
    d = root / "relation_labels" / scene
    d.mkdir(parents=True)
    (d / "q1.txt").write_text("1\n1\n2\n0\n" if labels_ok else "1\n2\n")
    return scene


def test_scannetpp_adapter_reads_the_scene_queries_and_their_vertex_labels(tmp_path):
    a = get_adapter("scannetpp")
    scene = pp_tree(tmp_path)
    inp = a.load_inputs(a.list_scenes(tmp_path)[0])
    v = a.load_mesh_vertices(inp)
    qs = a.load_queries(inp, len(v))
    assert [(q.query_id, q.subject, q.predicate, q.object) for q in qs] == [("q1", "cup", "standing on", "table")]
    assert qs[0].labels.tolist() == [1, 1, 2, 0] and inp.ref.name == scene


def test_scannetpp_adapter_checks_one_label_per_vertex(tmp_path):
    a = get_adapter("scannetpp")
    pp_tree(tmp_path, labels_ok=False)
    inp = a.load_inputs(a.list_scenes(tmp_path)[0])
    with pytest.raises(DatasetError, match=r"q1\.txt: expected 4 labels"):
        a.load_queries(inp, 4)
