"""From images to LangSplat language features: SAM masks, mask NMS, OpenCLIP crops (LangSplat's preprocess.py).

Public verbs: :func:`preprocess_scene` (a folder of images -> a ``language_features`` folder,
resumable), :func:`preprocess_file` (one image), :func:`preprocess_image` (one array, in memory).
Heavy models load lazily from local checkpoints (``PreprocessConfig``); ``import relags.preprocess``
imports neither torch nor the model packages.
"""

from relags.preprocess.layout import assemble_view, capped_size, image_stem, write_view
from relags.preprocess.nms import mask_nms
from relags.preprocess.scene import ImageRecord, list_images, load_models, preprocess_file, preprocess_image, preprocess_scene

__all__ = [
    "ImageRecord", "assemble_view", "capped_size", "image_stem", "list_images", "load_models", "mask_nms",
    "preprocess_file", "preprocess_image", "preprocess_scene", "write_view",
]  # fmt: skip
