"""RGB images of a scene's views, loaded one at a time."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from relags.errors import InputError
from relags.scene import Camera

IMAGE_EXTENSIONS = (".png", ".jpg", ".jpeg", ".JPG", ".PNG", ".JPEG")


class ImageViews(Sequence):
    """The RGB image of each camera, read from ``folder/<camera.name><ext>`` when indexed.

    ``views[i]`` is an (H, W, 3) uint8 array at camera i's size (resized with bilinear filtering
    when the file's size differs, as when features were extracted at a lower resolution).
    """

    def __init__(self, folder: str | Path, cameras: Sequence[Camera]):
        self.folder = Path(folder)
        if not self.folder.is_dir():
            raise InputError(self.folder, "images folder not found")
        self.cameras = list(cameras)

    def __len__(self) -> int:
        return len(self.cameras)

    def path(self, i: int) -> Path:
        """The image file of view ``i``."""
        name = self.cameras[i].name
        for ext in IMAGE_EXTENSIONS:
            p = self.folder / f"{name}{ext}"
            if p.is_file():
                return p
        raise InputError(self.folder / name, f"no image for view {name!r} (looked for {', '.join(IMAGE_EXTENSIONS)})")

    def __getitem__(self, i):  # type: ignore[override]
        if isinstance(i, slice):
            return [self[j] for j in range(*i.indices(len(self)))]
        from PIL import Image, UnidentifiedImageError

        p, cam = self.path(i), self.cameras[i]
        try:
            with Image.open(p) as im:
                im = im.convert("RGB")
                if im.size != (cam.width, cam.height):
                    im = im.resize((cam.width, cam.height), Image.BILINEAR)
                return np.asarray(im, dtype=np.uint8)
        except (UnidentifiedImageError, OSError) as e:
            raise InputError(p, f"not a readable image: {e.__class__.__name__}") from None
