"""A small set of PNGs showing what the system did on one scene, for the HTML report.

:func:`gallery` renders one view of a scene output folder coloured at every level, two example
queries over it (one object-level, one part-level) and the scene graph (the inter-object graph and
one object's intra-object graph), each a small PNG.
"""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

from relags.errors import InputError
from relags.viz.levels import ViewRender, cluster_map, level_panel, render_view
from relags.viz.names import cluster_names
from relags.viz.overlay import gaussian_mask
from relags.scene_query import parse_query, run_query
from relags.viz.picture import png_bytes, scaled_camera
from relags.scene_output import SceneOutput, load_scene_output, run_config
from relags.viz.views import MIN_FRAC, candidate_views, scene_truth, shown_objects

log = logging.getLogger(__name__)


def gt_query_levels(out: SceneOutput) -> dict[str, str]:
    """Category → ``"object"`` | ``"part"`` from the scene's LERF-style ground truth
    (``inputs.gt.lerf_query_levels`` in the manifest), or {} when the scene has none."""
    import json

    p = ((out.manifest.get("inputs") or {}).get("gt") or {}).get("lerf_query_levels")
    if not p:
        return {}
    try:
        data = json.loads(Path(p).read_text())
    except (OSError, ValueError):
        log.warning("cannot read query levels %s", p)
        return {}
    return {str(k): str(v) for k, v in data.items()} if isinstance(data, dict) else {}


def default_queries(
    views: Mapping[int, ViewRender], out: SceneOutput, names: dict[tuple[int, int], str], encoder=None, cfg=None,
    scene_view: int | None = None,
) -> list[tuple[str, str]]:
    """``[(kind, query), ...]``: an object-level and a part-level example query.

    With ground-truth query levels (:func:`gt_query_levels`) and an encoder: of each kind, the
    query whose best match scores highest among those whose result covers at least 0.5 % of one
    of ``views`` (ties: the first in alphabetical order). Otherwise, from ``names``: the names of
    the top-level and of the level-1 cluster that cover the most pixels of ``scene_view``
    (distinct names). Fewer when the views show fewer.
    """
    levels = gt_query_levels(out)
    if levels and encoder is not None:
        picked = []
        for kind in ("object", "part"):
            best, best_score = None, -np.inf
            for q in sorted(k for k, v in levels.items() if v == kind):
                res = run_query(out, q, encoder, None, cfg)
                seen = any(gaussian_mask(v.dominant, res.gaussians).mean() >= MIN_FRAC for v in views.values())
                if res.matches and seen and res.matches[0].score > best_score:
                    best, best_score = q, res.matches[0].score
            if best is not None:
                picked.append((kind, best))
        return picked
    view = views[scene_view if scene_view is not None else min(views)]
    picked: list[tuple[str, str]] = []
    for kind, lv in (("object", out.n_levels), ("part", 1)):
        m = cluster_map(view.dominant, out.labels[lv - 1])
        ids, counts = np.unique(m[m >= 0], return_counts=True)
        for c in ids[np.argsort(-counts, kind="stable")]:
            nm = names.get((lv, int(c)))
            if nm and nm != "?" and nm not in (q for _, q in picked):
                picked.append((kind, nm))
                break
    return picked


def default_triplet(out: SceneOutput, names: Mapping[tuple[int, int], str]) -> tuple[str, tuple[int, int] | None] | None:
    """An example triplet query ``"s|p|o"`` and its GT (subject, object) instance ids.

    From the scene's ScanNet++-style query file (``inputs.gt.scannetpp_queries``): the first query
    whose subject and object classes differ (else the first). Otherwise the top level's most
    confident edge whose top predicate is not ``none``, named with ``names`` (no GT ids).
    """
    p = ((out.manifest.get("inputs") or {}).get("gt") or {}).get("scannetpp_queries")
    if p:
        import pandas as pd

        try:
            q = pd.read_csv(p)
            row = next((r for r in q.itertuples() if r.subject != r.object), next(q.itertuples()))
            return f"{row.subject}|{row.predicate}|{row.object}", (int(row.subject_id), int(row.object_id))
        except (OSError, ValueError, StopIteration, AttributeError) as e:
            log.warning("gallery: no triplet from %s: %s", p, e)
    top = out.n_levels
    e = out.edges[out.edges["level"] == top] if len(out.edges) else out.edges
    best = None
    for r in e.itertuples():
        preds = [x for x in zip(r.predicates, r.scores) if x[0] != "none"]
        s, d = names.get((top, int(r.src))), names.get((top, int(r.dst)))
        if preds and s and d and s != "?" and d != "?" and (best is None or preds[0][1] > best[0]):
            best = (float(preds[0][1]), f"{s}|{preds[0][0]}|{d}")
    return (best[1], None) if best else None


def _renders(out: SceneOutput, cfg, view: int | None, truth, render_side: int, device: str) -> dict[int, ViewRender]:
    cams = out.cameras
    if view is not None and not 0 <= view < len(cams):
        raise InputError(out.cameras_path, f"view {view} out of range: the scene has {len(cams)} cameras")
    idx = [view] if view is not None else candidate_views(len(cams), truth, [c.name for c in cams])
    near = cfg.render.near
    return {i: render_view(out.scene, scaled_camera(cams[i], render_side), device=device, near=near) for i in idx}


def scene_view(views: Mapping[int, ViewRender], truth, out: SceneOutput) -> tuple[int, str]:
    """The view showing the most GT objects (or top-level clusters) and a note saying so."""
    counts = {i: shown_objects(v, truth, out.labels[-1]) for i, v in views.items()}
    best = max(views, key=lambda i: (counts[i][0], -i))
    n, what = counts[best]
    return best, (f"{n} {what}, the most of {len(views)} views tried" if len(views) > 1 else f"{n} {what}")


def _level_items(out: SceneOutput, v: ViewRender, sv: int, note: str, max_width: int) -> list[tuple[str, bytes]]:
    items = []
    for lv in range(1, out.n_levels + 1):
        n = int(np.unique(cluster_map(v.dominant, out.labels[lv - 1]))[1:].size) if v.dominant.size else 0
        panel = level_panel(v, out.labels[lv - 1 : lv])
        items.append((f"level {lv}: {n} clusters in view {v.name or sv}" + (f" ({note})" if lv == 1 else ""),
                      png_bytes(panel, max_width)))  # fmt: skip
    return items


def _queries_todo(out, views, names, encoder, cfg, sv, queries) -> list[tuple[str, object]]:
    """``[(kind, query)]``: the given queries (kind from the GT levels; triplets as (text, None)),
    or the defaults: object, part and triplet."""
    if queries is not None:
        levels = gt_query_levels(out)
        return [("triplet", (q, None)) if isinstance(parse_query(q), tuple) else (levels.get(q, ""), q) for q in queries]
    todo: list = default_queries(views, out, names, encoder, cfg, sv)
    trip = default_triplet(out, names)
    if trip is not None:
        todo.append(("triplet", trip))
    return todo


def _names_and_encoder(out, cfg, vocabulary, queries, encoder) -> tuple[dict[tuple[int, int], str], object]:
    """Cluster names from ``vocabulary`` (none without one) and the text encoder (the run's when needed and not given)."""
    names: dict[tuple[int, int], str] = {}
    if vocabulary is not None or (queries is None and gt_query_levels(out)):
        from relags.encoders import get_encoder

        encoder = encoder or get_encoder(cfg.encoder.text)
    if vocabulary is not None:
        names = cluster_names(out.features, vocabulary, encoder)
    return names, encoder


def _query_items(out, cfg, todo, views, truth, names, encoder, predicate_encoder, device, max_width, picked: list,
                 strict: bool) -> list[tuple[str, bytes]]:  # fmt: skip
    """One item per query of ``todo``; a failing default query (``strict`` False) is skipped with a warning."""
    from relags.viz.gallery_items import query_item

    items = []
    for kind, q in todo:
        try:
            items.append(query_item(out, cfg, kind, q, views, truth, names, encoder, predicate_encoder, device,
                                    max_width, collect=picked))  # fmt: skip
        except (ValueError, IndexError) as e:  # e.g. an encoder whose size does not match the stored features
            if strict:
                raise
            log.warning("gallery: example query %r skipped: %s", q, " ".join(str(e).split()))
    return items


def gallery(
    scene_out_dir: str | Path,
    *,
    view: int | None = None,
    queries: Sequence[str] | None = None,
    vocabulary: Sequence[str] | None = None,
    encoder=None,
    predicate_encoder=None,
    max_width: int = 480,
    render_side: int = 320,
    device: str = "cpu",
    graph_top_k: int = 2,
    collect: dict | None = None,
) -> list[tuple[str, bytes]]:
    """Small PNGs of one scene: levels, example queries and the scene graph.

    Args:
        scene_out_dir: a scene output folder (``gaussians.parquet``, ``clusters.parquet``,
            ``edges.parquet``, ``manifest.json`` naming the input PLY and cameras).
        view: index of the camera to render; default (None): the levels in the view of
            :func:`scene_view` and each query in the view where its selection is largest and
            most central (:func:`relags.viz.views.placement_score`; a view with GT for it first).
        queries: query texts (``"s|p|o"`` for a triplet); default (None): an object-level, a
            part-level (:func:`default_queries`) and a triplet query (:func:`default_triplet`).
        vocabulary: class names used to label clusters (and to pick the default queries).
        encoder, predicate_encoder: text encoders (default: the run's, from its manifest).
        max_width: width of the PNGs in pixels.
        render_side: views are rendered with their longer side at most this many pixels.
        device: rasteriser device.
        graph_top_k: the graphs draw each node's this many most confident non-``none`` edges.
        collect: when given, filled with what the interactive scene page reuses: ``out``,
            ``view`` (the scene view), ``queries`` ([(label, Gaussians, object Gaussians)]),
            ``names``, ``vocabulary`` and ``encoder``.

    Returns:
        ``[(title, png_bytes), ...]``: one per level, one per query (prediction outlined, with the
        GT mask and their IoU beside it where the scene has GT for it), the top-k inter-object
        graph, one ego graph per queried object and, when the scene has intra-object edges, one
        object's intra-object graph.
    """
    from relags.viz.gallery_items import graph_items

    out = load_scene_output(scene_out_dir)
    cfg = run_config(out)
    truth = scene_truth(out)
    views = _renders(out, cfg, view, truth, render_side, device)
    sv, note = scene_view(views, truth, out)
    v = views[sv]
    items = _level_items(out, v, sv, note, max_width)
    names, encoder = _names_and_encoder(out, cfg, vocabulary, queries, encoder)
    todo = _queries_todo(out, views, names, encoder, cfg, sv, queries)
    picked: list = []
    items += _query_items(out, cfg, todo, views, truth, names, encoder, predicate_encoder, device, max_width, picked,
                          strict=queries is not None)  # fmt: skip
    items += graph_items(out, cfg, names, max_width, [q for _, q in todo], graph_top_k, encoder, predicate_encoder)
    if collect is not None:
        collect.update(out=out, view=sv, queries=picked, names=names, vocabulary=vocabulary, encoder=encoder)
    return items


def _default_vocabulary() -> tuple[str, ...] | None:
    try:
        from relags.datasets.vocab import classes160

        return classes160()
    except (ImportError, InputError) as e:
        log.warning("no class vocabulary for the gallery: %s", e)
        return None


def gallery_html(title: str, items: Sequence[tuple[str, bytes]], links: str = "") -> str:
    """One scene's gallery as an HTML fragment: an ``<h3>``, ``links`` (HTML) and one ``<figure>``
    per image, the PNGs embedded as base64 data URIs (the page stays a single file)."""
    import base64
    import html

    figs = "".join(
        f"<figure class='gallery-item{' wide' if t.startswith('scene graph') else ''}'><img alt='{html.escape(t, quote=True)}' "
        f"src='data:image/png;base64,{base64.b64encode(data).decode()}'>"
        f"<figcaption>{html.escape(t)}</figcaption></figure>"
        for t, data in items
    )
    return f"<h3>{html.escape(title)}</h3>{links}<div class='gallery'>{figs}</div>"


GALLERY_CSS = (
    ".gallery{display:flex;flex-wrap:wrap;gap:8px;align-items:flex-start}"
    ".gallery-item{margin:0;max-width:480px}.gallery-item.wide{max-width:720px}"
    ".gallery-item figcaption{font-size:12px;color:#444}"
)
"""CSS for :func:`gallery_html` fragments."""


def _scene_folders(out: Path, dataset: str, scene: str, info: dict) -> list[Path]:
    """Where a run keeps a scene's outputs: the default variant first, then the others in order."""
    folders = [out / dataset / scene]
    folders += [out / "variants" / v / dataset / scene for v in info.get("variants", {}) if v != "default"]
    return folders


def run_gallery_html(info: dict, max_scenes: int = 2, vocabulary: Sequence[str] | None = None,
                     pages_dir: str | Path | None = None, **kwargs) -> str:  # fmt: skip
    """The gallery section of a benchmark report, from its ``run.json`` contents.

    Scene outputs are looked up at ``<info["out"]>/<info["dataset"]>/<scene>`` (the default
    variant), else ``<out>/variants/<variant>/<dataset>/<scene>`` for the run's other variants;
    the first ``max_scenes`` scenes that have one are shown. A scene whose gallery cannot
    be drawn (e.g. its input PLY has moved) is skipped with a warning, so the report never fails
    because of it.

    Args:
        info: the run's ``run.json`` (keys ``out``, ``dataset``, ``scenes``).
        max_scenes: most scenes shown.
        vocabulary: class names (default: the 160 3DSSG classes, when available).
        pages_dir: also write each shown scene's interactive page and full graph there
            (:func:`relags.viz.scene_files.write_scene_files`) and link them, relative to the
            folder above (the run folder).
        **kwargs: passed to :func:`gallery`.

    Returns:
        ``"<h2>Gallery</h2>..."``, or ``""`` when no scene output was found.
    """
    out, dataset = info.get("out"), info.get("dataset")
    if not out or not dataset:
        return ""
    vocabulary = _default_vocabulary() if vocabulary is None else vocabulary
    parts = []
    for scene in info.get("scenes", []):
        if len(parts) >= max_scenes:
            break
        folder = next((f for f in _scene_folders(Path(out), dataset, scene, info) if (f / "gaussians.parquet").is_file()), None)
        if folder is None:
            continue
        try:
            got: dict = {}
            items = gallery(folder, vocabulary=vocabulary, collect=got, **kwargs)
            links = ""
            if pages_dir is not None:
                from relags.viz.scene_files import write_scene_files

                links = write_scene_files(Path(pages_dir), scene, got)
            parts.append(gallery_html(scene, items, links))
        except Exception as e:  # noqa: BLE001 - a picture must never sink the report
            log.warning("gallery of %s skipped: %s", folder, " ".join(str(e).split()) or type(e).__name__)
    return f"<h2>Gallery</h2>{''.join(parts)}" if parts else ""
