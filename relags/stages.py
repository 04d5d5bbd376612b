"""The pipeline's stages: what each one reads, what it writes and the one library call it makes.

A :class:`Stage` declares the RunConfig sections and the scene inputs whose content enters its
cache key (:meth:`Stage.key_parts`; :func:`relags.manifest.stage_keys` chains the keys in stage
order) and the artifacts it writes. Its ``run`` receives exactly that declaration: a
:class:`StageView` of the context whose ``cfg`` answers only the sections the key covers — the
stage's own, those of the stages before it (their keys are chained into this one) and the
documented exceptions in ``unkeyed`` — and raises :class:`UndeclaredConfigError` on any other, so
the key and the call cannot silently disagree.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Mapping

import numpy as np
import pandas as pd

from relags import artifacts as A
from relags.config import config_hash
from relags.context import StageContext
from relags.errors import InputError
from relags.frames import clusters_frame, gaussians_frame, graph_from_frames, merge_boxes

log = logging.getLogger(__name__)


class UndeclaredConfigError(AttributeError):
    """A stage read a config section that its declaration (and so its cache key) does not cover."""


@dataclass(frozen=True)
class Stage:
    """One pipeline stage.

    Attributes:
        name: stage name (a manifest key and a timings row).
        config: RunConfig sections whose values enter the cache key.
        inputs: SceneInputs fields whose content hashes enter the cache key.
        writes: artifacts the stage writes or updates.
        run: ``run(view) -> {artifact: frame}``; it stores its objects in ``view.memo``.
        gpu: whether the stage rasterises (it asks for a GPU when ``render.device`` is cuda).
        extra_key: ``extra_key(ctx, cfgd, input_hash) -> (config parts, input parts)`` added to the
            key when a config choice brings in more (the graph's LLM source); its config parts'
            sections become readable too.
        run_identity: the key also holds the dataset, the variant and the whole config's hash, so
            ``run`` receives the whole RunConfig (``evaluate``: its rows carry them).
        unkeyed: sections ``run`` reads that the key does NOT cover, each with its reason below
            (``load`` only checks; ``hierarchy`` only prepares lift's visibility cache).
    """

    name: str
    config: tuple[str, ...]
    inputs: tuple[str, ...]
    writes: tuple[str, ...]
    run: Callable[["StageView"], dict[str, pd.DataFrame]]
    gpu: bool = False
    extra_key: Callable[[StageContext, Mapping[str, Any], Callable[[str], Any]], tuple[dict, dict]] | None = None
    run_identity: bool = False
    unkeyed: tuple[str, ...] = ()

    def key_parts(self, ctx: StageContext, cfgd: Mapping[str, Any], input_hash: Callable[[str], Any]) -> dict[str, Any]:
        """What this stage's cache key hashes (besides its name and the upstream keys).

        Args:
            ctx: the scene's context.
            cfgd: ``to_dict(ctx.cfg)``.
            input_hash: input field name -> its content hash.
        """
        conf = {s: cfgd[s] for s in self.config}
        ins = {n: input_hash(n) for n in self.inputs}
        if self.run_identity:
            conf = {**conf, "dataset": ctx.dataset, "variant": ctx.variant, "config_hash": config_hash(ctx.cfg)}
        if self.extra_key is not None:
            more_conf, more_ins = self.extra_key(ctx, cfgd, input_hash)
            conf, ins = {**conf, **more_conf}, {**ins, **more_ins}
        return {**conf, "inputs": ins}

    def readable(self, ctx: StageContext) -> frozenset[str]:
        """The config sections ``run`` may read: its key's, its upstream stages' and ``unkeyed``."""
        names = [s.name for s in STAGES]
        upstream = STAGES[: names.index(self.name) + 1] if self.name in names else (self,)
        sections = {sec for s in upstream for sec in s.config} | set(self.unkeyed)
        if self.extra_key is not None:
            from relags.config import to_dict

            sections |= set(self.extra_key(ctx, to_dict(ctx.cfg), lambda n: None)[0])
        return frozenset(sections)


class StageConfig:
    """The run config as one stage sees it: only the sections its declaration covers."""

    def __init__(self, cfg, stage: str, sections: frozenset[str]):
        self._cfg, self._stage, self._sections = cfg, stage, sections

    def __getattr__(self, name: str):
        if name.startswith("_") or name in self._sections:
            return getattr(self._cfg, name)
        raise UndeclaredConfigError(
            f"stage {self._stage!r} read config section {name!r}, which its cache key does not cover "
            f"(declare it in relags.stages.STAGES); it may read {sorted(self._sections)}"
        )


class StageView:
    """A stage's window on its :class:`StageContext`: everything but ``cfg`` passes through."""

    def __init__(self, ctx: StageContext, stage: Stage):
        self._ctx = ctx
        self.cfg = ctx.cfg if stage.run_identity else StageConfig(ctx.cfg, stage.name, stage.readable(ctx))

    def __getattr__(self, name: str):
        return getattr(self._ctx, name)

    def encoder(self, which: str = "text"):
        """The ``encoder.<which>`` encoder (``text`` or ``predicate``)."""
        from relags.encoders import get_encoder

        return get_encoder(getattr(self.cfg.encoder, which))


# --------------------------------------------------------------------------- the stage calls


def _run_load(ctx: StageView) -> dict[str, pd.DataFrame]:
    scene, cams = ctx.scene(), ctx.cameras()
    if ctx.inputs.language is not None:
        views = ctx.views()
        if len(views) != len(cams):
            raise InputError(ctx.inputs.language, f"expected language features for {len(cams)} views, found {len(views)}")
        views.check()  # shapes, 3-d features, sizes vs the cameras: from the headers, before any view is rendered
        _check_some_masks(ctx.inputs.language, views)
        from relags.encoder_fit import check_encoders_fit, feature_dim

        dim = feature_dim(views)
        planned = ctx.memo.get("planned", STAGE_NAMES)
        if dim is not None and any("encoder" in get_stage(s).config for s in planned):
            # the query/class-name encoder (and GNN) must fit the features: fail before prune
            # (a run up to lift, `relags hierarchy`, encodes no text and needs neither)
            check_encoders_fit(dim, ctx.cfg, ctx.inputs.language, graph="graph" in planned)
    log.info("%s: %d Gaussians, %d views", ctx.scene_name, scene.n, len(cams))
    return {}


def _check_some_masks(folder: Path, views) -> None:
    """Refuse a scene none of whose views has a mask (only the .npy headers are read).

    Without one mask there is nothing to lift: every cluster would keep a zero feature and every
    metric would be a meaningless 0, so the scene fails at ``load`` with this reason instead.
    """
    shapes = getattr(views, "shapes", None)
    rows = [shapes(i)[1][0] for i in range(len(views))] if shapes else [v.features.shape[0] for v in views]
    if len(rows) and max(rows) == 0:
        n = len(rows)
        raise InputError(folder, f"no mask in any of the {n} views (every _f.npy has 0 feature rows): nothing to lift")


def _run_prune(ctx: StageView) -> dict[str, pd.DataFrame]:
    from relags.prune import prune_gaussians

    render = ctx.cfg.render
    res = prune_gaussians(ctx.scene(), ctx.cameras(), ctx.cfg.prune, device=render.device, near=render.near)
    ctx.memo["prune"] = res
    return {"gaussians": gaussians_frame(res)}


def _run_hierarchy(ctx: StageView) -> dict[str, pd.DataFrame]:
    from relags.hierarchy import build_hierarchy

    pr = ctx.prune()
    if np.asarray(pr.kept).size == 0:  # nothing is visible enough: say so, with the knob, naming the scene
        n, tau = int(np.asarray(pr.max_weight).shape[0]), ctx.cfg.prune.tau_contrib
        raise InputError(
            ctx.inputs.ply,
            f"pruning kept 0 of {n} Gaussians: none has a blending weight above prune.tau_contrib={tau:g} in any of "
            f"the {len(ctx.cameras())} views (cameras looking away, or all Gaussians transparent); nothing to cluster",
        )
    h = build_hierarchy(
        ctx.scene(), ctx.cameras(), ctx.views(), ctx.cfg.hierarchy, keep=pr.kept, render_cfg=ctx.cfg.render, lift_cfg=ctx.cfg.lift
    )
    ctx.memo["hierarchy"] = h
    return {"gaussians": gaussians_frame(pr, h)}


def _run_lift(ctx: StageView) -> dict[str, pd.DataFrame]:
    from relags.lift import aggregate_features

    h = ctx.hierarchy()
    res = aggregate_features(ctx.scene(), ctx.cameras(), ctx.views(), h, ctx.cfg.lift, ctx.cfg.hierarchy, ctx.cfg.render)
    if not any(np.asarray(nv).any() for nv in res.n_views):  # masks exist but none covers a kept Gaussian
        raise InputError(
            ctx.inputs.language, "no mask of any view covers a kept Gaussian: no cluster got a language feature"
        )
    ctx.memo["lift"] = res
    return {"clusters": clusters_frame(ctx.scene(), h, res)}


def _run_graph(ctx: StageView) -> dict[str, pd.DataFrame]:
    from relags.graph import build_scene_graph
    from relags.io import ImageViews

    extra = {"cameras": ctx.cameras()}  # the GNN's reference view (relags.graph.frame), the LLM's views
    if ctx.cfg.graph.source == "llm":  # Set-of-Mark lifting renders the views and reads the images
        cams = ctx.cameras()
        folder = ctx.inputs.images
        images = ImageViews(folder, cams) if folder is not None and Path(folder).is_dir() else None  # else rendered RGB
        extra = {"cameras": cams, "images": images, "llm_cfg": ctx.cfg.llm}
    sg = build_scene_graph(ctx.scene(), ctx.hierarchy(), ctx.lift(), ctx.cfg.graph, ctx.encoder("predicate"), **extra)
    clusters = ctx.frame("clusters").drop(columns=["obb_center", "obb_axes", "obb_half_extents"], errors="ignore")
    if len(sg.boxes):  # keyed (level, cluster_id) with the three obb_* columns; levels without boxes stay empty
        clusters = merge_boxes(clusters, sg.boxes)
    # Later stages read the graph as it is stored (float32 boxes; the edges are float32 already), in
    # this process or another: an evaluation must not depend on whether the graph stage ran just before it.
    ctx.memo["graph"] = graph_from_frames(sg.edges, clusters)
    return {"clusters": clusters, "edges": sg.edges}


LLM_KEY_FIELDS = ("base_url", "model", "k_p", "min_mask_fraction")
"""The ``llm`` fields the LLM source's replies depend on (the rest: timeouts, retries, the key)."""


def _graph_llm_key(ctx: StageContext, cfgd: Mapping[str, Any], input_hash: Callable[[str], Any]) -> tuple[dict, dict]:
    """The LLM source's replies depend on the model and the images; the GNN's edges on the model's
    weights (the sha256 its model.json records: a model retrained over the same path re-runs the stage)."""
    if cfgd["graph"]["source"] != "llm":
        from relags.graph.predict import model_digest

        return {}, {"gnn_model": model_digest(cfgd["graph"]["model"] or None)}
    return {"llm": {k: cfgd["llm"][k] for k in LLM_KEY_FIELDS}}, {"images": input_hash("images")}


def _run_evaluate(ctx: StageView) -> dict[str, pd.DataFrame]:
    from relags.eval import evaluate_scene

    for getter in (ctx.scene, ctx.cameras, ctx.prune, ctx.hierarchy, ctx.lift, ctx.graph):
        getter()
    m = evaluate_scene(ctx.dataset, ctx.inputs, ctx.outputs(), ctx.cfg)
    m = m.assign(dataset=ctx.dataset, scene=ctx.scene_name, variant=ctx.variant, config_hash=config_hash(ctx.cfg))
    m["k"] = m["k"].astype(float)
    m["value"] = m["value"].astype(float)
    cols = [c.name for c in A.SCHEMAS["metrics"] if c.required or c.name in m.columns]  # 'note': why a value is NaN
    return {"metrics": m[cols].sort_values(["task", "metric", "k"], kind="stable").reset_index(drop=True)}


STAGES: tuple[Stage, ...] = (
    # load only checks (the encoders must fit the features): a refusal caches nothing, so encoder
    # and graph stay out of its key
    Stage("load", (), ("ply", "cameras", "language"), (), _run_load, unkeyed=("encoder", "graph")),
    Stage("prune", ("render", "prune"), (), ("gaussians",), _run_prune, gpu=True),
    # hierarchy reads lift.visible_weight only to shape the in-memory visibility it hands to lift,
    # which lift checks against its own config (relags/lift.py): the labels do not depend on it
    Stage("hierarchy", ("render", "hierarchy"), (), ("gaussians",), _run_hierarchy, gpu=True, unkeyed=("lift",)),
    Stage("lift", ("render", "lift"), (), ("clusters",), _run_lift, gpu=True),
    Stage("graph", ("graph", "encoder"), (), ("clusters", "edges"), _run_graph, extra_key=_graph_llm_key),
    Stage("evaluate", ("query", "encoder"), ("gt",), ("metrics",), _run_evaluate, run_identity=True),
)
"""The stages in order. ``annotate`` runs them without ``evaluate``."""

STAGE_NAMES = tuple(s.name for s in STAGES)


def get_stage(name: str) -> Stage:
    """The stage called ``name`` (KeyError when there is none)."""
    for s in STAGES:
        if s.name == name:
            return s
    raise KeyError(name)
