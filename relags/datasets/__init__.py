"""Dataset adapters: turn a dataset root into scene references and per-scene inputs.

Adapter modules (``synthetic``, ``scannet``, ``threedssg``, ``lerf``, ``scannetpp``) each expose
``list_scenes(root, scenes=None) -> list[SceneRef]`` and ``load_inputs(ref) -> SceneInputs``
(see :mod:`relags.datasets.base`). The top-level ``datasets/`` folder holds their data (manifests,
vocabularies, query files), not code.
"""

from relags.datasets.base import SceneInputs, SceneRef, get_adapter

__all__ = ["SceneInputs", "SceneRef", "get_adapter"]
