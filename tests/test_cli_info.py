"""``relags info`` through the real CLI."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np

from flows.cli import main

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests" / "io"))
from _io_helpers import planted_view, random_scene, ring_cameras  # noqa: E402

from relags.io import write_colmap_binary, write_gaussians, write_language_features, write_points_ply  # noqa: E402
from relags.io.points import PointCloud  # noqa: E402


def _relags() -> list[str]:
    exe = Path(sys.executable).parent / "relags"
    return [str(exe)] if exe.exists() else [sys.executable, "-m", "flows.cli"]


def test_info_json_on_the_donut_through_the_console_script(real_data):
    r = subprocess.run([*_relags(), "info", str(real_data / "donut_3dgs.ply"), "--json"], cwd=ROOT,
                       capture_output=True, text=True, timeout=120)  # fmt: skip
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)
    assert (d["type"], d["count"], d["kind"], d["sh_degree"]) == ("gaussians", 45624, "3dgs", 0)
    assert d["extra"] == {} and d["normals"] is False
    lo, hi = np.array(d["bounds"]["min"]), np.array(d["bounds"]["max"])
    assert (hi > lo).all()
    assert 0 < d["opacity"]["min"] <= d["opacity"]["median"] <= d["opacity"]["max"] < 1


def test_info_text_on_a_2dgs_scene_with_extra_properties(tmp_path, capsys):
    s = random_scene(30, 2, "2dgs", extra=True)
    write_gaussians(s, tmp_path / "s.ply")
    assert main(["info", str(tmp_path / "s.ply")]) == 0
    out = capsys.readouterr().out
    assert "count: 30" in out and "kind: 2dgs" in out and "sh_degree: 2" in out
    assert "label=int32" in out and "flag=uint8" in out
    lo = s.means.min(0)
    assert f"{lo[0]:.6g}" in out


def test_info_on_cameras_points_and_language_features(tmp_path, capsys):
    cams = ring_cameras(3)
    write_colmap_binary(cams, tmp_path / "scene" / "sparse" / "0")
    assert main(["info", str(tmp_path / "scene"), "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert (d["type"], d["format"], d["count"]) == ("cameras", "colmap", 3)
    assert d["image_sizes"] == {"64x48": 3} and d["fx"] == {"min": 50.0, "max": 52.0}
    assert d["fy"] == {"min": 50.5, "max": 52.5}
    for i in range(2):
        write_language_features(tmp_path / "lf", planted_view(f"v{i}"))
    assert main(["info", str(tmp_path / "lf"), "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert (d["views"], d["feature_dim"], d["map_sizes"]) == (2, 5, {"8x6": 2})
    assert d["masks_per_level"]["s"] == {"min": 3.0, "mean": 3.0, "max": 3.0}
    assert d["masks_per_level"]["m"]["max"] == 2.0 and d["masks_per_level"]["l"]["max"] == 1.0
    pc = PointCloud(xyz=np.zeros((5, 3)), props={"label": np.arange(5, dtype=np.int32)})
    write_points_ply(tmp_path / "p.ply", pc)
    assert main(["info", str(tmp_path / "p.ply"), "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert (d["type"], d["count"], d["properties"]) == ("points", 5, {"label": "int32"})


def test_info_on_a_bad_file_prints_one_line_and_exits_2(tmp_path):
    p = tmp_path / "bad.ply"
    p.write_bytes(b"ply\nformat binary_little_endian 1.0\nelement vertex 99\nproperty float x\nend_header\n")
    r = subprocess.run([*_relags(), "info", str(p)], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and r.stdout == ""
    err = r.stderr.strip()
    assert "\n" not in err and str(p) in err and "truncated" in err
