"""The synthetic generator: seeded indoor rooms with parts, written in the real datasets' formats.

:mod:`relags.synth.synthetic` is the entry point (``generate_dataset``) and the ``synthetic``
dataset adapter (``list_scenes``, ``load_inputs``); the other modules are its parts (layout, objects,
primitives, Gaussians, cameras, masks, relations, ground truth). See ``docs/synthetic.md``.
"""
