"""Open-vocabulary 3D scene graphs (paper §3.3, ALGORITHMS.md §5).

- :mod:`relags.graph.geometry`: PCA boxes (HALF extents), 19-d node/edge descriptors, gaps, IoU.
- :mod:`relags.graph.model`: the edge-aware graph transformer (torch; training only).
- :mod:`relags.graph.train`, :mod:`relags.graph.data`: training on 3DSSG-format scans.
- :mod:`relags.graph.predict`: onnxruntime inference, ``GraphModel.load()`` (shipped by default).
- :mod:`relags.graph.llm`: Set-of-Mark relation lifting with an OpenAI-compatible endpoint.
- :func:`build_scene_graph`: a scene's inter- and intra-object graphs.

Importing this package does not import torch.
"""

from relags.graph.build import EDGE_COLUMNS, SceneGraph, build_scene_graph

__all__ = ["EDGE_COLUMNS", "SceneGraph", "build_scene_graph"]
