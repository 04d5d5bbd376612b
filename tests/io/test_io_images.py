"""ImageViews: one RGB image per camera, read when indexed."""

import numpy as np
import pytest
from PIL import Image

from relags.errors import InputError
from relags.io import ImageViews
from relags.scene import Camera


def _cam(name, w=8, h=6):
    return Camera(viewmat=np.eye(4), K=np.array([[10.0, 0, w / 2], [0, 10.0, h / 2], [0, 0, 1]]), width=w, height=h, name=name)


def test_image_views_read_each_cameras_image_at_the_camera_size(tmp_path):
    a = (np.arange(6 * 8 * 3) % 251).astype(np.uint8).reshape(6, 8, 3)
    Image.fromarray(a).save(tmp_path / "v0.png")
    Image.fromarray(np.full((12, 16, 3), 7, np.uint8)).save(tmp_path / "v1.png")
    views = ImageViews(tmp_path, [_cam("v0"), _cam("v1")])
    assert len(views) == 2
    np.testing.assert_array_equal(views[0], a)
    assert views[1].shape == (6, 8, 3) and (views[1] == 7).all()


def test_a_missing_or_corrupt_image_is_one_line_naming_the_file(tmp_path):
    (tmp_path / "bad.png").write_bytes(b"not a png")
    views = ImageViews(tmp_path, [_cam("absent"), _cam("bad")])
    with pytest.raises(InputError, match="absent.*no image for view"):
        views[0]
    with pytest.raises(InputError, match=r"bad\.png: not a readable image"):
        views[1]
    with pytest.raises(InputError, match="images folder not found"):
        ImageViews(tmp_path / "nope", [])
