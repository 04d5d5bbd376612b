"""Import ``open_clip`` where torchvision cannot be imported.

open_clip imports torchvision at module level for its PIL transforms (``transform.py``) and for
``FrozenBatchNorm2d`` (``utils.py``, ResNet towers only). Neither is used here: the crops are made
as LangSplat makes them (:mod:`relags.preprocess.crops`) and the tower is a ViT. Where torchvision
is missing, or present but unusable (PyPI's torchvision beside the CPU build of torch 2.13 fails
with "operator torchvision::nms does not exist"), open_clip is imported with a stand-in that only
defines those names, each raising when used; the stand-in leaves ``sys.modules`` right after the
import, so no other library sees it.
"""

from __future__ import annotations

import enum
import importlib.machinery
import sys
import types


class _Unavailable:
    def __init__(self, *args, **kwargs):
        raise RuntimeError("torchvision is not usable in this environment; relags makes its own CLIP crops")


def _standin() -> dict[str, types.ModuleType]:
    tv = types.ModuleType("torchvision")
    tv.__path__ = []  # a package, for the submodule imports
    tr = types.ModuleType("torchvision.transforms")
    tr.__path__ = []
    for name in ("Normalize", "Compose", "RandomResizedCrop", "ToTensor", "Resize", "CenterCrop", "ColorJitter", "Grayscale"):
        setattr(tr, name, type(name, (_Unavailable,), {}))
    tr.InterpolationMode = enum.Enum("InterpolationMode", "NEAREST BILINEAR BICUBIC BOX HAMMING LANCZOS")
    fn = types.ModuleType("torchvision.transforms.functional")

    def _missing(name):
        raise AttributeError(f"torchvision.transforms.functional.{name}: torchvision is not usable here")

    fn.__getattr__ = _missing
    ops, misc = types.ModuleType("torchvision.ops"), types.ModuleType("torchvision.ops.misc")
    ops.__path__ = []
    misc.FrozenBatchNorm2d = type("FrozenBatchNorm2d", (_Unavailable,), {})
    tv.transforms, tr.functional, tv.ops, ops.misc = tr, fn, ops, misc
    mods = (tv, tr, fn, ops, misc)
    for m in mods:
        m.__spec__ = importlib.machinery.ModuleSpec(m.__name__, None, is_package=hasattr(m, "__path__"))
    return {m.__name__: m for m in mods}


def _purge(prefix: str) -> None:
    for name in [n for n in sys.modules if n == prefix or n.startswith(prefix + ".")]:
        del sys.modules[name]


def import_open_clip():
    """The ``open_clip`` module (imported normally when torchvision works)."""
    if "open_clip" in sys.modules:
        return sys.modules["open_clip"]
    try:
        import open_clip

        return open_clip
    except ModuleNotFoundError as e:
        if e.name == "open_clip":
            raise
    except (ImportError, RuntimeError, OSError):  # a torchvision that fails to load its operators
        pass
    _purge("open_clip")
    try:  # open_clip's hf_model imports transformers, which probes torchvision once: let it see the real state
        import transformers  # noqa: F401
    except Exception:  # noqa: BLE001 - optional: open_clip runs without it
        pass
    saved = {n: sys.modules.pop(n) for n in [n for n in sys.modules if n == "torchvision" or n.startswith("torchvision.")]}
    stand = _standin()
    sys.modules.update(stand)
    try:
        import open_clip
    finally:
        for name in stand:
            sys.modules.pop(name, None)
        sys.modules.update(saved)
    return open_clip
