"""Camera files: cameras.json, COLMAP text/binary, transforms.json, format detection, real data."""

from __future__ import annotations

import json
import logging
import struct
import sys
from pathlib import Path

import numpy as np
import pytest

from relags.io import (
    camera_format,
    read_cameras,
    read_colmap_points,
    write_cameras_json,
    write_colmap_binary,
    write_colmap_text,
    write_transforms_json,
)
from relags.io.colmap import qvec_to_rotmat, rotmat_to_qvec
from relags.io.points import PointCloud
from relags.scene import Camera

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
from _io_helpers import look_at, ring_cameras  # noqa: E402


def _same(a: list[Camera], b: list[Camera], atol: float) -> None:
    assert len(a) == len(b)
    for x, y in zip(a, b):
        assert (x.name, x.width, x.height) == (y.name, y.width, y.height)
        np.testing.assert_allclose(x.viewmat, y.viewmat, rtol=0, atol=atol)
        np.testing.assert_allclose(x.K, y.K, rtol=0, atol=atol)


def _orthonormalised(cams: list[Camera]) -> list[Camera]:
    out = []
    for c in cams:
        u, _, vt = np.linalg.svd(np.asarray(c.R, np.float64))
        vm = np.asarray(c.viewmat, np.float64).copy()
        vm[:3, :3] = u @ vt
        out.append(Camera(vm, np.asarray(c.K, np.float64), c.width, c.height, c.name))
    return out


@pytest.fixture(scope="module")
def garden_cameras(real_data) -> list[Camera]:
    d = np.load(real_data / "garden_sfm.npz")
    h, w = int(d["height"]), int(d["width"])
    assert (h, w) == (420, 648) and d["viewmats"].shape == (3, 4, 4)
    return [Camera(d["viewmats"][i].astype(np.float64), d["Ks"][i].astype(np.float64), w, h, f"garden_{i}")
            for i in range(3)]  # fmt: skip


def test_quaternion_conversions_invert_each_other():
    rng = np.random.default_rng(0)
    for _ in range(20):
        q = rng.normal(size=4)
        q = q / np.linalg.norm(q) * np.sign(q[0])
        R = qvec_to_rotmat(q)
        np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-14)
        assert np.linalg.det(R) == pytest.approx(1.0, abs=1e-14)
        np.testing.assert_allclose(rotmat_to_qvec(R), q, atol=1e-14)


def test_quaternion_of_a_90_degree_turn_about_z_is_planted():
    R = np.array([[0.0, -1, 0], [1, 0, 0], [0, 0, 1]])
    np.testing.assert_allclose(rotmat_to_qvec(R), [np.sqrt(0.5), 0, 0, np.sqrt(0.5)], atol=1e-15)


@pytest.mark.parametrize("writer", ["text", "binary", "json", "transforms"])
def test_cameras_round_trip_through_every_writer(tmp_path, writer):
    cams = ring_cameras(5, centred=False)
    target = {"text": tmp_path / "sparse" / "0", "binary": tmp_path / "m", "json": tmp_path / "cameras.json",
              "transforms": tmp_path / "transforms.json"}[writer]  # fmt: skip
    {"text": write_colmap_text, "binary": write_colmap_binary, "json": write_cameras_json,
     "transforms": write_transforms_json}[writer](cams, target)  # fmt: skip
    got = read_cameras(tmp_path if writer == "text" else target)
    _same(cams, got, atol=1e-12)


def test_colmap_text_and_binary_read_back_identically(tmp_path, garden_cameras):
    write_colmap_binary(garden_cameras, tmp_path / "bin")
    write_colmap_text(garden_cameras, tmp_path / "txt")
    b, t = read_cameras(tmp_path / "bin"), read_cameras(tmp_path / "txt")
    for x, y in zip(b, t):
        np.testing.assert_array_equal(x.viewmat, y.viewmat)  # repr floats: text is exact
        np.testing.assert_array_equal(x.K, y.K)
        assert (x.name, x.width, x.height) == (y.name, y.width, y.height)


def test_garden_cameras_read_back_from_colmap_and_cameras_json(tmp_path, garden_cameras):
    # The npz poses are float32, so their rotations are orthonormal only to ~1e-7; a COLMAP
    # quaternion stores the nearest rotation. Exact comparisons use the orthonormalised poses.
    ortho = _orthonormalised(garden_cameras)
    write_colmap_binary(garden_cameras, tmp_path / "bin")
    write_colmap_text(garden_cameras, tmp_path / "txt")
    write_cameras_json(ortho, tmp_path / "cameras.json")
    _same(ortho, read_cameras(tmp_path / "bin"), atol=1e-9)
    _same(ortho, read_cameras(tmp_path / "txt"), atol=1e-9)
    _same(ortho, read_cameras(tmp_path / "cameras.json"), atol=1e-9)
    _same(garden_cameras, read_cameras(tmp_path / "bin"), atol=1e-6)
    entry = json.loads((tmp_path / "cameras.json").read_text())[0]
    assert entry["cx"] == pytest.approx(324.1875) and entry["width"] == 648  # off-centre principal point kept


def test_cameras_json_follows_the_3dgs_convention(tmp_path):
    # position = camera centre, rotation = camera-to-world; a centred camera has no cx/cy keys.
    vm = look_at((1.0, 2.0, 3.0), (0.0, 0.0, 0.0))
    cam = Camera(vm, np.array([[100.0, 0, 32], [0, 90, 24], [0, 0, 1]]), 64, 48, "a")
    write_cameras_json([cam], tmp_path / "c.json")
    e = json.loads((tmp_path / "c.json").read_text())[0]
    assert set(e) == {"id", "img_name", "width", "height", "position", "rotation", "fx", "fy"}
    np.testing.assert_allclose(e["position"], [1.0, 2.0, 3.0], atol=1e-12)
    np.testing.assert_allclose(np.array(e["rotation"]), vm[:3, :3].T, atol=1e-15)
    hand = [{"id": 0, "img_name": "b", "width": 10, "height": 8, "position": [0, 0, -5],
             "rotation": np.eye(3).tolist(), "fx": 7.0, "fy": 6.0}]  # fmt: skip
    (tmp_path / "h.json").write_text(json.dumps(hand))
    (c,) = read_cameras(tmp_path / "h.json")
    np.testing.assert_allclose(c.viewmat[:3, 3], [0, 0, 5])
    np.testing.assert_allclose(c.K, [[7, 0, 5], [0, 6, 4], [0, 0, 1]])


def test_transforms_json_flips_opengl_y_and_z(tmp_path):
    # Planted: an OpenGL camera at (0, 0, 4) looking down −z with y up is an OpenCV camera whose
    # world-to-camera rotation is diag(1, −1, −1).
    frames = [{"file_path": "images/frame_0001.jpg", "transform_matrix": [[1, 0, 0, 0], [0, 1, 0, 0],
               [0, 0, 1, 4], [0, 0, 0, 1]]}]  # fmt: skip
    (tmp_path / "transforms.json").write_text(json.dumps(
        {"fl_x": 100.0, "fl_y": 101.0, "cx": 30.0, "cy": 20.0, "w": 64, "h": 40, "frames": frames}))
    (c,) = read_cameras(tmp_path)
    np.testing.assert_allclose(c.R, np.diag([1.0, -1.0, -1.0]), atol=0)
    np.testing.assert_allclose(c.t, [0, 0, 4], atol=0)
    np.testing.assert_allclose(c.center, [0, 0, 4], atol=0)
    assert c.name == "frame_0001" and (c.width, c.height) == (64, 40)
    np.testing.assert_allclose(c.K, [[100, 0, 30], [0, 101, 20], [0, 0, 1]])
    # The world origin is in front of the camera (z > 0 in camera coordinates).
    assert (c.viewmat @ [0, 0, 0, 1])[2] == pytest.approx(4.0)


def test_transforms_json_per_frame_intrinsics_and_camera_angle(tmp_path):
    eye = np.eye(4).tolist()
    frames = [{"file_path": "a.png", "transform_matrix": eye},
              {"file_path": "b.png", "transform_matrix": eye, "fl_x": 10.0, "w": 20, "h": 10}]  # fmt: skip
    (tmp_path / "t.json").write_text(json.dumps({"camera_angle_x": np.pi / 2, "w": 100, "h": 80, "frames": frames}))
    a, b = read_cameras(tmp_path / "t.json")
    assert a.fx == pytest.approx(50.0) and a.fy == pytest.approx(50.0) and (a.cx, a.cy) == (50.0, 40.0)
    assert (b.fx, b.fy, b.width, b.height, b.cx, b.cy) == (10.0, 10.0, 20, 10, 10.0, 5.0)


def test_colmap_simple_radial_and_opencv_read_as_pinholes_with_a_warning(tmp_path, caplog):
    (tmp_path / "cameras.txt").write_text(
        "# c\n1 SIMPLE_RADIAL 64 48 50 32 24 0.1\n2 OPENCV 64 48 50 51 31 23 0.1 0 0 0\n3 SIMPLE_PINHOLE 64 48 55 32 24\n"
    )
    (tmp_path / "images.txt").write_text("# i\n1 1 0 0 0 0 0 0 1 a.jpg\n\n2 1 0 0 0 1 2 3 2 b.JPG\n1 2 -1\n"
                                         "3 1 0 0 0 0 0 1 3 c.png\n\n")  # fmt: skip
    with caplog.at_level(logging.WARNING):
        a, b, c = read_cameras(tmp_path)
    assert "SIMPLE_RADIAL" in caplog.text and "OPENCV" in caplog.text and "distortion" in caplog.text
    np.testing.assert_allclose(a.K, [[50, 0, 32], [0, 50, 24], [0, 0, 1]])
    np.testing.assert_allclose(b.K, [[50, 0, 31], [0, 51, 23], [0, 0, 1]])
    np.testing.assert_allclose(c.K, [[55, 0, 32], [0, 55, 24], [0, 0, 1]])
    assert [x.name for x in (a, b, c)] == ["a", "b", "c"]
    np.testing.assert_allclose(b.t, [1, 2, 3])


def test_colmap_binary_from_hand_packed_bytes(tmp_path):
    # Bytes packed here by hand, independently of the writer: SIMPLE_PINHOLE camera, one image with two 2D points.
    cams = struct.pack("<Q", 1) + struct.pack("<iiQQ3d", 7, 0, 30, 20, 25.0, 15.0, 10.0)
    q = [np.cos(0.25), 0, np.sin(0.25), 0]
    img = struct.pack("<Q", 1) + struct.pack("<i7di", 3, *q, 0.5, -1.0, 2.0, 7) + b"x/y.png\x00"
    img += struct.pack("<Q", 2) + struct.pack("<ddq", 1.0, 2.0, -1) + struct.pack("<ddq", 3.0, 4.0, 5)
    pts = struct.pack("<Q", 1) + struct.pack("<Q3d3BdQ", 5, 1.0, 2.0, 3.0, 10, 20, 30, 0.5, 1)
    pts += struct.pack("<ii", 3, 1)  # a track of one (image, point2D) pair
    for name, blob in (("cameras.bin", cams), ("images.bin", img), ("points3D.bin", pts)):
        (tmp_path / name).write_bytes(blob)
    (c,) = read_cameras(tmp_path / "images.bin")
    assert (c.name, c.width, c.height) == ("x/y", 30, 20)
    np.testing.assert_allclose(c.K, [[25, 0, 15], [0, 25, 10], [0, 0, 1]])
    ang = 0.5  # rotation by 2·0.25 rad about y
    Ry = np.array([[np.cos(ang), 0, np.sin(ang)], [0, 1, 0], [-np.sin(ang), 0, np.cos(ang)]])
    np.testing.assert_allclose(c.R, Ry, atol=1e-15)
    p = read_colmap_points(tmp_path)
    np.testing.assert_array_equal(p.xyz, [[1, 2, 3]])
    np.testing.assert_array_equal(p.colors, [[10, 20, 30]])
    assert p.props["point3D_id"].tolist() == [5]


def test_colmap_points_round_trip_in_text_and_binary(tmp_path):
    rng = np.random.default_rng(1)
    pts = PointCloud(xyz=rng.normal(size=(9, 3)), colors=rng.integers(0, 256, (9, 3)).astype(np.uint8))
    cams = ring_cameras(2)
    for writer, sub in ((write_colmap_text, "t"), (write_colmap_binary, "b")):
        writer(cams, tmp_path / sub, points=pts)
        got = read_colmap_points(tmp_path / sub)
        np.testing.assert_array_equal(got.xyz, pts.xyz)
        np.testing.assert_array_equal(got.colors, pts.colors)
        assert got.props["point3D_id"].tolist() == list(range(1, 10))


def test_format_is_detected_from_the_path(tmp_path):
    cams = ring_cameras(2)
    write_colmap_binary(cams, tmp_path / "scene" / "sparse" / "0")
    write_cameras_json(cams, tmp_path / "model" / "cameras.json")
    write_transforms_json(cams, tmp_path / "ns" / "transforms.json")
    assert camera_format(tmp_path / "scene") == ("colmap", tmp_path / "scene" / "sparse" / "0")
    assert camera_format(tmp_path / "scene" / "sparse" / "0" / "cameras.bin")[0] == "colmap"
    assert camera_format(tmp_path / "model") == ("3dgs", tmp_path / "model" / "cameras.json")
    assert camera_format(tmp_path / "ns" / "transforms.json")[0] == "nerfstudio"
    assert camera_format(tmp_path / "ns") == ("nerfstudio", tmp_path / "ns" / "transforms.json")
    for p in ("scene", "model", "ns"):
        _same(cams, read_cameras(tmp_path / p), atol=1e-12)


def test_transforms_json_accepts_3x4_matrices_and_warns_about_distortion(tmp_path, caplog):
    cams = ring_cameras(2)
    write_transforms_json(cams, tmp_path / "transforms.json")
    data = json.loads((tmp_path / "transforms.json").read_text())
    for fr in data["frames"]:
        fr["transform_matrix"] = fr["transform_matrix"][:3]
    data["k1"] = 0.05
    (tmp_path / "transforms.json").write_text(json.dumps(data))
    with caplog.at_level(logging.WARNING):
        got = read_cameras(tmp_path / "transforms.json")
    assert "distortion" in caplog.text
    _same(cams, got, atol=1e-12)
