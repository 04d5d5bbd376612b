"""A small set of PNGs showing what the system did on one scene, for the HTML report.

:func:`gallery` renders one view of a scene output folder coloured at every level, two example
queries over it (one object-level, one part-level) and the scene graph (the inter-object graph and
one object's intra-object graph), each a small PNG.
"""

from __future__ import annotations

import io
import logging
from pathlib import Path
from typing import Sequence

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from PIL import Image

from relags.config import RunConfig, from_dict
from relags.errors import InputError
from relags.scene import Camera
from relags.viz.graph_draw import graph_figure, object_graph_figure, top_ancestors
from relags.viz.levels import ViewRender, cluster_map, level_panel, render_view
from relags.viz.names import cluster_names
from relags.viz.overlay import gaussian_mask, overlay_figure, query_overlay
from relags.viz.scene_out import SceneOutput, load_scene_output

log = logging.getLogger(__name__)


def png_bytes(item: np.ndarray | Figure, max_width: int = 480) -> bytes:
    """PNG bytes of an (H, W, 3) uint8 image (downscaled to ``max_width``) or a Figure (drawn
    ``max_width`` pixels wide)."""
    buf = io.BytesIO()
    if isinstance(item, Figure):
        FigureCanvasAgg(item)
        item.savefig(buf, format="png", dpi=max_width / item.get_figwidth())
    else:
        img = Image.fromarray(np.asarray(item, np.uint8))
        if img.width > max_width:
            img = img.resize((max_width, max(1, round(img.height * max_width / img.width))), Image.NEAREST)
        img.save(buf, format="PNG", optimize=True)
    return buf.getvalue()


def scaled_camera(camera: Camera, max_side: int) -> Camera:
    """The camera with its image shrunk so that its longer side is at most ``max_side`` pixels."""
    s = min(1.0, max_side / max(camera.width, camera.height))
    if s >= 1.0:
        return camera
    K = np.array(camera.K, np.float64)
    K[:2] *= s
    return Camera(camera.viewmat, K, max(1, round(camera.width * s)), max(1, round(camera.height * s)), camera.name)


def run_config(out: SceneOutput) -> RunConfig:
    """The run config recorded in the scene's manifest (defaults when absent)."""
    return from_dict(RunConfig, out.manifest.get("config") or {}, "manifest.json config")


def parse_query(text: str) -> str | tuple[str, str, str]:
    """``"a|b|c"`` → the triplet (subject, predicate, object); any other text is a plain query.

    >>> parse_query("chair | standing on | floor")
    ('chair', 'standing on', 'floor')
    """
    parts = [p.strip() for p in text.split("|")]
    if len(parts) == 3 and all(parts):
        return parts[0], parts[1], parts[2]
    return text.strip()


def run_query(out: SceneOutput, query: str | tuple[str, str, str], encoder=None, predicate_encoder=None, cfg=None):
    """Run a text (tree search) or triplet query on a scene output; returns a ``QueryResult``.

    Args:
        out: the scene output.
        query: a text, or a (subject, predicate, object) triplet.
        encoder: text encoder for queries (default: the run's ``encoder.text``).
        predicate_encoder: encoder for the predicate (default: the run's ``encoder.predicate``).
        cfg: the RunConfig (default: the manifest's).
    """
    from relags.encoders import get_encoder
    from relags.query import negatives_for, triplet_search, tree_search

    cfg = cfg or run_config(out)
    encoder = encoder or get_encoder(cfg.encoder.text)
    neg = negatives_for(cfg.query.relevancy, encoder)
    if isinstance(query, tuple):
        predicate_encoder = predicate_encoder or get_encoder(cfg.encoder.predicate)
        s, o = encoder.encode([query[0], query[2]])
        p = predicate_encoder.encode([query[1]])[0]
        return triplet_search(s, p, o, out.features, out, out.edges, cfg.query, neg)
    return tree_search(encoder.encode([query])[0], out.features, out, cfg.query, neg)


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
    view: ViewRender, out: SceneOutput, names: dict[tuple[int, int], str], encoder=None, cfg=None
) -> list[str]:
    """An object-level and a part-level example query for ``view``.

    With ground-truth query levels (:func:`gt_query_levels`) and an encoder: of each kind, the
    query whose best match scores highest among those whose result covers at least 0.5 % of the
    view (ties: the first in alphabetical order). Otherwise, from ``names``: the names of the
    top-level and of the level-1 cluster that cover the most pixels (distinct names). Fewer when
    the view shows fewer.
    """
    levels = gt_query_levels(out)
    if levels and encoder is not None:
        picked = []
        min_px = 0.005 * view.dominant.size
        for kind in ("object", "part"):
            best, best_score = None, -np.inf
            for q in sorted(k for k, v in levels.items() if v == kind):
                res = run_query(out, q, encoder, None, cfg)
                seen = gaussian_mask(view.dominant, res.gaussians).sum() >= min_px
                if res.matches and seen and res.matches[0].score > best_score:
                    best, best_score = q, res.matches[0].score
            if best is not None:
                picked.append(best)
        return picked
    picked: list[str] = []
    for lv in (out.n_levels, 1):
        m = cluster_map(view.dominant, out.labels[lv - 1])
        ids, counts = np.unique(m[m >= 0], return_counts=True)
        for c in ids[np.argsort(-counts, kind="stable")]:
            nm = names.get((lv, int(c)))
            if nm and nm != "?" and nm not in picked:
                picked.append(nm)
                break
    return picked


def _busiest_object(out: SceneOutput, part_level: int) -> int | None:
    e = out.edges
    if not len(e) or part_level >= out.n_levels:
        return None
    e = e[e["level"] == part_level]
    if not len(e):
        return None
    anc = top_ancestors(out.clusters, part_level)
    objs, counts = np.unique(anc[e["src"].to_numpy(np.int64)], return_counts=True)
    return int(objs[np.argmax(counts)])


def gallery(
    scene_out_dir: str | Path,
    *,
    view: int = 0,
    queries: Sequence[str] | None = None,
    vocabulary: Sequence[str] | None = None,
    encoder=None,
    predicate_encoder=None,
    max_width: int = 480,
    render_side: int = 320,
    device: str = "cpu",
) -> list[tuple[str, bytes]]:
    """Small PNGs of one scene: levels, example queries and the scene graph.

    Args:
        scene_out_dir: a scene output folder (``gaussians.parquet``, ``clusters.parquet``,
            ``edges.parquet``, ``manifest.json`` naming the input PLY and cameras).
        view: index of the camera to render.
        queries: query texts (``"s|p|o"`` for a triplet); default (None): an object-level and a
            part-level query (:func:`default_queries`: from the scene's ground-truth query levels,
            else named from ``vocabulary``; none when it has neither).
        vocabulary: class names used to label clusters (and to pick the default queries).
        encoder, predicate_encoder: text encoders (default: the run's, from its manifest).
        max_width: width of the PNGs in pixels.
        render_side: the view is rendered with its longer side at most this many pixels.
        device: rasteriser device.

    Returns:
        ``[(title, png_bytes), ...]``: one per level, one per query, the inter-object graph and,
        when the scene has intra-object edges, one object's intra-object graph.
    """
    out = load_scene_output(scene_out_dir)
    cams = out.cameras
    if not 0 <= view < len(cams):
        raise InputError(out.cameras_path, f"view {view} out of range: the scene has {len(cams)} cameras")
    cfg = run_config(out)
    cam = scaled_camera(cams[view], render_side)
    v = render_view(out.scene, cam, device=device, near=cfg.render.near)
    items: list[tuple[str, bytes]] = []
    for lv in range(1, out.n_levels + 1):
        n = int(np.unique(cluster_map(v.dominant, out.labels[lv - 1]))[1:].size) if v.dominant.size else 0
        panel = level_panel(v, out.labels[lv - 1 : lv])
        items.append((f"level {lv}: {n} clusters in view {cam.name or view}", png_bytes(panel, max_width)))
    names: dict[tuple[int, int], str] = {}
    if vocabulary is not None:
        from relags.encoders import get_encoder

        encoder = encoder or get_encoder(cfg.encoder.text)
        names = cluster_names(out.features, vocabulary, encoder)
    if queries is None:
        if gt_query_levels(out):
            from relags.encoders import get_encoder

            encoder = encoder or get_encoder(cfg.encoder.text)
        queries = default_queries(v, out, names, encoder, cfg)
    for q in queries:
        parsed = parse_query(q)
        res = run_query(out, parsed, encoder, predicate_encoder, cfg)
        ov = query_overlay(v, res, out.labels, names)
        shown = f"<{' | '.join(parsed)}>" if isinstance(parsed, tuple) else repr(parsed)
        title = f"query {shown} ({res.mode})"
        items.append((title, png_bytes(overlay_figure(ov, title), max_width)))
    items.append(("scene graph: objects", png_bytes(graph_figure(out.clusters, out.edges, names=names), max_width)))
    part = cfg.graph.intra_level
    obj = _busiest_object(out, part)
    if obj is not None:
        fig = object_graph_figure(out.clusters, out.edges, obj, part, names=names)
        items.append((f"scene graph: parts of object #{obj}", png_bytes(fig, max_width)))
    return items



def _default_vocabulary() -> tuple[str, ...] | None:
    try:
        from relags.datasets.vocab import classes160

        return classes160()
    except (ImportError, InputError) as e:
        log.warning("no class vocabulary for the gallery: %s", e)
        return None


def gallery_html(title: str, items: Sequence[tuple[str, bytes]]) -> str:
    """One scene's gallery as an HTML fragment: an ``<h3>`` and one ``<figure>`` per image, the
    PNGs embedded as base64 data URIs (the page stays a single file)."""
    import base64
    import html

    figs = "".join(
        f"<figure class='gallery-item'><img alt='{html.escape(t, quote=True)}' "
        f"src='data:image/png;base64,{base64.b64encode(data).decode()}'>"
        f"<figcaption>{html.escape(t)}</figcaption></figure>"
        for t, data in items
    )
    return f"<h3>{html.escape(title)}</h3><div class='gallery'>{figs}</div>"


GALLERY_CSS = (
    ".gallery{display:flex;flex-wrap:wrap;gap:8px;align-items:flex-start}"
    ".gallery-item{margin:0;max-width:480px}.gallery-item figcaption{font-size:12px;color:#444}"
)
"""CSS for :func:`gallery_html` fragments."""


def _scene_folders(out: Path, dataset: str, scene: str, info: dict) -> list[Path]:
    """Where a run keeps a scene's outputs: the default variant first, then the others in order."""
    folders = [out / dataset / scene]
    folders += [out / "variants" / v / dataset / scene for v in info.get("variants", {}) if v != "default"]
    return folders


def run_gallery_html(info: dict, max_scenes: int = 2, vocabulary: Sequence[str] | None = None, **kwargs) -> str:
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
            parts.append(gallery_html(scene, gallery(folder, vocabulary=vocabulary, **kwargs)))
        except Exception as e:  # noqa: BLE001 - a picture must never sink the report
            log.warning("gallery of %s skipped: %s", folder, " ".join(str(e).split()) or type(e).__name__)
    return f"<h2>Gallery</h2>{''.join(parts)}" if parts else ""
