"""Run configuration: one frozen dataclass per stage, composed into :class:`RunConfig`.

Every field carries its documentation in ``metadata["help"]`` (it becomes CLI help). Defaults are
the paper's values as stated in ``ALGORITHMS.md``. The resolved config is saved as YAML beside the
outputs and its :func:`config_hash` keys the cache: the same values give the same hash in every
process and on every machine.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import typing
from dataclasses import dataclass, field, fields, is_dataclass, replace
from pathlib import Path
from typing import Any, Iterable

import yaml

from relags.errors import ConfigError
from relags.settings import SETTINGS_ENV, SETTINGS_KEYS, read_settings, settings_path  # noqa: F401 - re-exported: callers import them from here


def F(default: Any, help: str) -> Any:  # noqa: A002 - "help" reads best at the call sites
    """A documented dataclass field."""
    return field(default=default, metadata={"help": help})


@dataclass(frozen=True)
class RenderConfig:
    """Rasterisation shared by every stage that renders."""

    device: str = F("cpu", "Where to rasterise: 'cpu' (numba) or 'cuda' (torch).")
    near: float = F(0.2, "Gaussians with view depth <= near are culled (ALGORITHMS.md §1).")


@dataclass(frozen=True)
class PruneConfig:
    """Maximum Weight Pruning (paper §3.2, ALGORITHMS.md §2)."""

    enabled: bool = F(True, "Apply MWP; when false every Gaussian is kept.")
    tau_contrib: float = F(5e-4, "Keep Gaussians whose max weight over all views is > tau_contrib (strict).")


@dataclass(frozen=True)
class HierarchyConfig:
    """THGS hierarchy: KNN graph, SAM reweighting, cut-pursuit superpoints, level merging (§3)."""

    knn_k: int = F(10, "Neighbours per Gaussian in the 6-D KNN graph (§3a).")
    knn_color_weight: float = F(0.3, "Weight of rgb in the 6-D KNN space [x, y, z, w·r, w·g, w·b].")
    knn_radius: float = F(2.0, "Neighbours farther than this in the 6-D space are dropped.")
    code_dim: int = F(20, "Dimension of the random unit mask codes used for tracing (§3b).")
    zero_scale: float = F(1.0, "Scale of the background code while tracing (0.2 for LERF, 1 for ScanNet).")
    reweight_tau: float = F(0.85, "Cosine above which a traced Gaussian takes a mask label in reweighting (§3b).")
    reweight_neg: float = F(0.1, "d' = d + neg_step·neg − pos_step·pos: step for differing labels.")
    reweight_pos: float = F(0.02, "Step for equal labels in the reweighting.")
    reweight_clamp: float = F(25.0, "neg and pos are clamped to [0, clamp].")
    cp_coord_weight: float = F(0.1, "Cut-pursuit weight of the position coordinates (on squared differences).")
    cp_edge_scale: float = F(0.1, "Cut-pursuit edge weight = scale / (1 + d'/mean(d')).")
    cp_min_comp: int = F(10, "Cut-pursuit minimum component size.")
    cp_iterations: int = F(15, "Cut-pursuit iterations.")
    cp_dif_tol: float = F(1e-2, "Cut-pursuit convergence tolerance.")
    cp_split_damp: float = F(0.7, "Cut-pursuit split damping ratio.")
    cp_threads: int = F(2, "Cut-pursuit threads. Its splits depend on the thread count, so it is fixed (not the machine's core count) to keep labels identical across machines and Dask workers; 0 = numba's thread count.")
    sh_viewpoint: tuple[float, float, float] = F((0.0, -1.0, 3.5), "Point from which SH colours are evaluated.")
    thres_connect: tuple[float, float, float] = F((0.9, 0.7, 0.7), "Region-growing thresholds of levels 1..3 (§3d).")
    merge_tau: float = F(0.85, "Cosine above which a traced Gaussian takes a mask label when merging.")
    trace: str = F("dominant", "How a Gaussian takes a mask label in a view: 'dominant' (ours: Σ w·code over the pixels where it has the largest weight; a Gaussian seen in no pixel takes none) or 'sum' (over every pixel it touches, the paper's eq. 3–4, which gives a small object's splats the wall's label where they spread onto it, and hidden Gaussians their occluder's). docs/hierarchy.md.")
    adj_knn: int = F(8, "Neighbours of Gaussian centres that define primitive adjacency.")
    adj_hops: int = F(2, "Primitive neighbours up to this many hops take part in region growing.")
    small_max_primitives: int = F(2, "At the last level, regions of <= this many primitives ...")
    small_min_gaussians: int = F(20, "... and fewer than this many Gaussians are merged into a neighbour.")
    blind_share: float = F(0.6, "A top-level cluster no view labels (an object's hidden back or rim) joins the labelled cluster receiving at least this share of its KNN edges to labelled clusters (ours, docs/hierarchy.md); <= 0 turns it off.")
    blind_min_share: float = F(0.1, "A top-level cluster in which fewer than this share of the Gaussians hold a last-level mask label in some view counts as blind too: its few labels are strays (boundary Gaussians under a neighbour's mask), not the object's own view (ours, docs/hierarchy.md); <= 0 counts only clusters with no label at all.")
    unlabelled_share: float = F(1.0, "A Gaussian that no view labels at any level and that is not a floater moves to another top-level cluster when at least this share of its labelled KNN neighbours, and 2 or more, lie there (a clock's rim that cut pursuit put into the wall's superpoint), at the lower levels into its voters' most frequent cluster inside it (ours, docs/hierarchy.md); <= 0 turns it off.")
    unlabelled_max_ratio: float = F(0.25, "... and only into a top-level cluster of at most this times the size of its own: a small object's rim leaves a wall's cluster, a ceiling's edge does not follow the wall (ours, docs/hierarchy.md); <= 0 drops the size condition.")
    detached_share: float = F(0.6, "After the blind join, a piece of a top-level cluster that the hierarchy's KNN graph (position and colour) holds apart from the cluster's largest piece (a cup's side that stray labels merged into the shelf) moves to the cluster receiving at least this share of its KNN edges to other clusters, when it has at least as many such edges as Gaussians (ours, docs/hierarchy.md); <= 0 turns it off.")
    detached_max_ratio: float = F(0.25, "... and only into a top-level cluster of at most this times the size of its own (ours, docs/hierarchy.md); <= 0 drops the size condition.")
    blind_nearest: str = F("position", "A blind unit with no KNN edge to a labelled cluster votes with its Gaussians' nearest labelled Gaussians by 'position' (3-D, ours, docs/hierarchy.md) or in the KNN graph's 'knn' space (position and weighted colour), where a colour gap, the reason it has no edge, decides.")
    blind_split_opacity: float = F(0.5, "A blind top-level cluster joins region by region (its level-(L-1) clusters): each region mostly of Gaussians at least this opaque is a unit, the translucent rest (floaters) one more; units with fewer KNN edges to labelled clusters than Gaussians first follow their cluster's opaque units, then vote (ours, docs/hierarchy.md); <= 0 joins whole clusters.")
    mask_split: int = F(5, "A superpoint is split where the views' masks separate its members: a view's mask holding at least this many of them is a node, nodes of different views sharing half their members one segment, segments one view has as different masks different pieces (ours, docs/hierarchy.md); <= 0 keeps cut pursuit's superpoints.")
    merge_veto: bool = F(True, "Region growing at a level caps a primitive pair's agreement by its agreement at each coarser level where both are labelled in a view and that level's agreement is under its own thres_connect (ours, docs/hierarchy.md): a cup that the object masks tell from the desk does not merge back into it at the part levels, where SAM missed its masks. False = the paper's per-level agreement.")
    floater_opacity: float = F(0.1, "At every level, a cluster's Gaussians below this opacity that hold a mask label in no view at any level (floaters in free air that cut pursuit put into a surface's superpoint) leave it for a companion cluster of their own, which gets no feature (ours, docs/hierarchy.md); 0.1 is where the ScanNet protocol ignores a Gaussian; <= 0 keeps them where merging put them.")
    bridge_gap: float = F(0.5, "Two top-level clusters that no 8-NN edge links join when the gap between them is at most this times the smaller one's box diagonal and the last level's masks agree on them (adj >= thres_connect[-1] over bridge_views or more views labelling both): an object whose parts do not touch in the splats, a lamp's stem inside its shade (ours, docs/hierarchy.md); <= 0 turns it off.")
    bridge_views: int = F(3, "... views of the last level that must label both clusters for hierarchy.bridge_gap to join them: a mask that merges two objects in one or two views is SAM's error, not evidence.")
    seed: int = F(0, "Seed of the random mask codes.")


@dataclass(frozen=True)
class LiftConfig:
    """Language lifting with ROFA (paper §3.2, ALGORITHMS.md §4)."""

    method: str = F("rofa", "'rofa' (outlier-aware) or 'mean' (THGS baseline: normalised sum).")
    tau_lang: float = F(3.0, "ROFA z-score threshold: keep views with s_i > centre − tau_lang·spread (lift.rofa_center).")
    rofa_center: str = F("median", "ROFA's centre and spread of the view scores: 'median' (ours, docs/hierarchy.md: median and 1.4826·MAD, robust when a cluster has few views) or 'mean' (the paper's: mean and std, which rejects nothing from a cluster of 10 views or fewer at tau_lang 3).")
    rofa_scope: str = F("mask", "What one ROFA verdict covers: 'mask' (ours, the default, docs/hierarchy.md: a view's mask whose feature ROFA rejected in the cluster holding most of the mask is left out of every cluster the mask labels in that view, so a two-view fragment of a door does not keep the door mask's outlier feature) or 'view' (the paper's: one cluster's feature from one view).")
    visible_weight: float = F(1e-4, "A Gaussian is visible in a view when its max weight there is > this.")
    ratio_min: float = F(0.3, "Cluster × mask ratios below this are set to 0.")
    view_weight: str = F("labelled_share", "A view feature's weight: 'labelled_share' (ours, the default, docs/hierarchy.md: the cluster's members that the view labels / members, times the cluster's share of the masks it takes its feature from, so a view whose mask merged a clock into the wall weighs as little as the clock's share of that mask), 'labelled' (ours, docs/hierarchy.md: the labelled share alone) or 'visible' (the paper's: visible members / members).")


@dataclass(frozen=True)
class EncoderConfig:
    """Text encoders for queries, class names and predicates."""

    text: str = F(
        "auto",
        "Text encoder, the language features' own: 'auto' (the one their relags_features.json names, "
        "written by relags preprocess; else minilm), 'minilm' (offline, shipped in a package), "
        "'open_clip:ARCH:/path/open_clip_pytorch_model.bin' (LangSplat: ViT-B-16) or a local "
        "sentence-transformers folder.",
    )
    predicate: str = F(
        "auto",
        "Predicate encoder, the graph model's own: 'auto' (the spec its model.json records, else minilm), "
        "'minilm', 'jina:/path/jina-embeddings-v3[:TASK[:DIM]]' (paper: text-matching, 512) or any text-encoder spec.",
    )


@dataclass(frozen=True)
class GraphConfig:
    """Open-vocabulary scene graph (paper §3.3, ALGORITHMS.md §5)."""

    source: str = F("gnn", "'gnn' (pretrained ONNX graph transformer) or 'llm' (Set-of-Mark lifting).")
    model: str = F("", "ONNX model path; empty = the model shipped with the package.")
    precision: str = F("int8", "GNN inference: 'int8' (its dynamically quantised copy, ~2-3x faster on the CPU, same held-out recall) or 'fp32'.")
    candidate_gap: float = F(5.0, "Candidate edges join clusters whose OBB gap is < this.")
    sor_neighbors: int = F(20, "Statistical outlier removal before box fitting: neighbours.")
    sor_std: float = F(2.0, "Statistical outlier removal: standard-deviation ratio.")
    box_opacity: float = F(0.5, "Boxes are fitted to a cluster's Gaussians at least this opaque when 4 or more are (ours, docs/relations.md): floaters of opacity 0.01 that joined a cup stretch its box over a metre; <= 0 fits every member (the paper's).")
    intra_level: int = F(2, "Level whose clusters form the intra-object graphs (parts of one object).")
    top_k: int = F(3, "Predicates stored per edge.")


@dataclass(frozen=True)
class LLMConfig:
    """Set-of-Mark relation lifting with an OpenAI-compatible endpoint. The API key comes from the
    environment (RELAGS_LLM_API_KEY) or the settings file, never from this config."""

    base_url: str = F("", "Base URL of the chat-completions API (RELAGS_LLM_BASE_URL when empty).")
    model: str = F("gpt-4o", "Model name sent to the API.")
    k_p: int = F(3, "Most frequent predicates kept per edge.")
    min_mask_fraction: float = F(0.0025, "Cluster masks under this fraction of the image are not marked.")
    timeout_s: float = F(60.0, "Per-request timeout in seconds.")
    retries: int = F(4, "Retries on 429 and 5xx, with exponential backoff.")


@dataclass(frozen=True)
class QueryConfig:
    """Multi-hierarchy tree search and triplet queries (paper §3.4, ALGORITHMS.md §6)."""

    relevancy: str = F(
        "auto",
        "'auto' (LERF's canonical-negative relevancy for CLIP-like encoders, open_clip:..., else cosine), "
        "'cosine' or 'lerf'.",
    )
    top_roots: int = F(10, "Root candidates taken at the top level.")
    min_root_size: int = F(50, "Roots of <= this many Gaussians are dropped (at the size_reference scale).")
    keep_roots: int = F(5, "Best roots kept after the size filter.")
    min_child_fraction: float = F(0.01, "Children under this fraction of the parent's size are ignored.")
    descend_margin: float = F(0.01, "A child replaces its parent in the tree search only when it scores more than this above it (ours; the paper: 0, any higher score; docs/evaluation.md, Queries).")
    pass_through: bool = F(True, "The tree search looks through a cluster whose only child holds all of it but min_child_fraction (the same Gaussians one level down), comparing the grandchildren with the cluster's score (ours; the paper stops there; docs/evaluation.md, Queries).")
    split_drop: float = F(0.25, "The tree search replaces a cluster none of whose children scores higher by its children within descend_margin of it, when its children with a feature holding >= split_share of it score this much or more below it: a mixture of objects (ours; docs/evaluation.md, Queries); 0 = the paper's rule.")
    split_share: float = F(0.1, "... the share of the cluster's Gaussians those low-scoring children must hold.")
    drop_next_root: bool = F(True, "The tree search's largest-drop cut also sees the drop from its last candidate to the best root it left out, so near-equal candidates that fill keep_roots (five pieces of one ceiling) are all kept when the next root scores far below (ours, docs/evaluation.md, Queries); False = the paper's cut over the candidates alone.")
    match_gap: float = F(0.15, "The tree search keeps, of the matches before the paper's largest drop, those scoring within this of the best (ours, docs/evaluation.md, Queries): a 'table' query whose table scores 0.995 does not also return the coffee table at 0.795; <= 0 = the paper's cut alone.")
    triplet_pass_through: bool = F(True, "... and so does the triplet search's candidate descent.")
    triplet_top: int = F(10, "Subject/object candidates per triplet query.")
    triplet_min_size: int = F(300, "Triplet candidates of <= this many Gaussians are dropped (at the size_reference scale).")
    size_reference: int = F(1_000_000, "Kept Gaussians of the scenes the paper's min_root_size/triplet_min_size are for; a scene of n kept Gaussians uses them × n / size_reference (ours, docs/evaluation.md, Queries); 0 = absolute sizes.")
    subject_min: float = F(0.55, "Minimum subject similarity for a triplet pair.")
    object_min: float = F(0.55, "Minimum object similarity for a triplet pair.")
    relation_min: float = F(0.4, "Minimum predicate–edge similarity for a triplet pair.")
    subject_margin: float = F(0.02, "triplet_rank 'paper': return up to 3 subjects within this of the best subject score.")
    triplet_rank: str = F(
        "relation",
        "'relation' (ours, docs/evaluation.md, Queries): the one (subject, object) candidate pair of best joint score, "
        "log relation + (subject gap + object gap) / text_tau, the relation a probability over the predicate vocabulary "
        "at the GNN's temperature and the gaps the text scores' distances to the best candidate; 'paper': pairs past "
        "subject_min/object_min/relation_min ranked by (subject, object, relation).",
    )
    text_tau: float = F(0.05, "triplet_rank 'relation': a subject or object text-score gap of this much to the best candidate costs the pair a factor e (ours, chosen on tuning seeds; docs/evaluation.md, Queries).")
    relation_tau: float = F(0.07, "Temperature of the per-edge softmax over predicates (triplet_rank 'relation'; the GNN's InfoNCE temperature).")


@dataclass(frozen=True)
class AnnotateConfig:
    """``relags annotate`` exports in the 3DSSG layout (docs/artifacts.md, "Annotations")."""

    predicate_margin: float = F(0.05, "A pair's predicates: the best one plus any whose score is within this of the best (edge scores as stored: cosines for the GNN, frequencies for LLM lifting); 'none' and names outside relationships.txt are then dropped.")
    max_predicates: int = F(3, "At most this many predicates per pair (bounded by graph.top_k, the predicates stored per edge).")
    labels: str = F("", "Open-vocabulary labels file (one label a line) ranked together with the 160 3DSSG classes; a cluster whose best match is one of these is named by it (global_id 0). Empty = the 160 classes only.")
    class_top_k: int = F(3, "Class candidates with their cosines kept per cluster in relationships_scores.json.")


@dataclass(frozen=True)
class PreprocessConfig:
    """Images -> LangSplat language features: SAM masks at 4 levels, mask NMS, OpenCLIP crops
    (LangSplat's preprocess.py; docs/preprocess.md). Only read by ``relags preprocess`` and the
    preprocess stage (scenes without language_features/)."""

    sam_model: str = F("vit_h", "SAM architecture: vit_h (LangSplat), vit_l or vit_b.")
    sam_checkpoint: str = F("", "Local SAM checkpoint file (e.g. sam_vit_h_4b8939.pth); nothing is downloaded.")
    clip_model: str = F("ViT-B-16", "OpenCLIP model name (LangSplat: ViT-B-16, laion2b_s34b_b88k).")
    clip_checkpoint: str = F("", "Local open_clip checkpoint file of clip_model (open_clip_pytorch_model.bin).")
    device: str = F("cpu", "torch device for SAM and CLIP: 'cpu' or 'cuda' (CLIP in fp16 on cuda, as LangSplat).")
    resolution: int = F(-1, "-1: images taller than 1080 px are scaled to 1080 px high (LangSplat); else the width in px.")
    points_per_side: int = F(32, "SAM point grid per side (LangSplat 32).")
    points_per_batch: int = F(64, "SAM points decoded at once (memory only; results do not depend on it).")
    pred_iou_thresh: float = F(0.7, "SAM: keep masks with predicted IoU > this (LangSplat 0.7).")
    stability_score_thresh: float = F(0.85, "SAM: keep masks with stability score >= this (LangSplat 0.85).")
    stability_score_offset: float = F(1.0, "SAM: logit offset of the stability score.")
    box_nms_thresh: float = F(0.7, "SAM: box NMS IoU within a crop (LangSplat 0.7).")
    crop_n_layers: int = F(1, "SAM: crop layers (LangSplat 1: the image plus 4 crops).")
    crop_nms_thresh: float = F(0.7, "SAM: box NMS IoU across crops.")
    crop_overlap_ratio: float = F(512 / 1500, "SAM: crop overlap.")
    crop_n_points_downscale_factor: int = F(1, "SAM: point grid downscale per crop layer (LangSplat 1).")
    min_mask_region_area: int = F(100, "SAM: holes and islands under this many px are removed (LangSplat 100).")
    nms_iou: float = F(0.8, "Mask NMS: drop masks whose IoU with a better one is > this (LangSplat 0.8).")
    nms_score: float = F(0.7, "Mask NMS: keep masks with stability x predicted IoU > this (LangSplat 0.7).")
    nms_inner: float = F(0.5, "Mask NMS: inner-containment threshold (LangSplat 0.5).")
    clip_batch: int = F(64, "Crops encoded at once by CLIP.")
    random_weights: bool = F(False, "TESTING ONLY: seeded random SAM and CLIP weights instead of checkpoints (features are meaningless).")
    sam_image_size: int = F(1024, "SAM input size (1024 for real checkpoints; smaller only with random_weights).")
    clip_image_size: int = F(224, "CLIP input size (224 for real checkpoints; smaller only with random_weights).")
    seed: int = F(42, "Seed of the random weights (LangSplat seeds 42).")


@dataclass(frozen=True)
class RunConfig:
    """Everything a scene run needs. ``relags --set stage.field=value`` overrides one field."""

    render: RenderConfig = field(default_factory=RenderConfig)
    prune: PruneConfig = field(default_factory=PruneConfig)
    hierarchy: HierarchyConfig = field(default_factory=HierarchyConfig)
    lift: LiftConfig = field(default_factory=LiftConfig)
    encoder: EncoderConfig = field(default_factory=EncoderConfig)
    graph: GraphConfig = field(default_factory=GraphConfig)
    llm: LLMConfig = field(default_factory=LLMConfig)
    query: QueryConfig = field(default_factory=QueryConfig)
    annotate: AnnotateConfig = field(default_factory=AnnotateConfig)
    preprocess: PreprocessConfig = field(default_factory=PreprocessConfig)


def to_dict(cfg: Any) -> dict[str, Any]:
    """Plain nested dict (tuples become lists) of a config dataclass."""
    return json.loads(json.dumps(dataclasses.asdict(cfg)))


def config_hash(cfg: Any) -> str:
    """Stable 16-hex-digit hash of a config's values (sorted keys, canonical JSON).

    >>> config_hash(PruneConfig()) == config_hash(PruneConfig(tau_contrib=5e-4))
    True
    """
    text = json.dumps(to_dict(cfg), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def _coerce(value: Any, tp: Any, where: str) -> Any:
    origin = typing.get_origin(tp)
    try:
        if tp is bool:
            if isinstance(value, bool):
                return value
            raise TypeError
        if tp in (int, float, str):
            if tp is int and isinstance(value, float) and not value.is_integer():
                raise TypeError
            if tp is str and not isinstance(value, str):
                raise TypeError
            return tp(value)
        if origin is tuple:
            args = typing.get_args(tp)
            vals = list(value)
            if len(vals) != len(args):
                raise TypeError
            return tuple(_coerce(v, a, where) for v, a in zip(vals, args))
    except (TypeError, ValueError):
        raise ConfigError(None, f"{where}: expected {getattr(tp, '__name__', tp)}, got {value!r}") from None
    return value


def from_dict(cls: type, data: dict[str, Any] | None, where: str = "config") -> Any:
    """Build a config dataclass from a (partial) nested dict; unknown keys are a ConfigError."""
    data = dict(data or {})
    hints = typing.get_type_hints(cls)
    known = {f.name for f in fields(cls)}
    unknown = sorted(set(data) - known)
    if unknown:
        raise ConfigError(None, f"{where}: unknown key {unknown[0]!r} (known: {', '.join(sorted(known))})")
    kwargs = {}
    for name, value in data.items():
        tp = hints[name]
        if is_dataclass(tp):
            if not isinstance(value, dict):
                raise ConfigError(None, f"{where}.{name}: expected a mapping, got {value!r}")
            kwargs[name] = from_dict(tp, value, f"{where}.{name}")
        else:
            kwargs[name] = _coerce(value, tp, f"{where}.{name}")
    return cls(**kwargs)


def load_config(path: str | Path | None = None, overrides: Iterable[str] = ()) -> RunConfig:
    """Resolve a run config: defaults, then a YAML file, then ``stage.field=value`` overrides."""
    data: dict[str, Any] = {}
    if path is not None:
        p = Path(path)
        try:
            loaded = yaml.safe_load(p.read_text())
        except OSError as e:
            raise ConfigError(p, f"cannot read config: {e.strerror}") from None
        except yaml.YAMLError as e:
            raise ConfigError(p, f"not valid YAML: {str(e).splitlines()[0]}") from None
        if loaded is not None and not isinstance(loaded, dict):
            raise ConfigError(p, "config must be a mapping of stage names to fields")
        data = loaded or {}
    for item in overrides:
        key, sep, raw = item.partition("=")
        parts = key.strip().split(".")
        if not sep or len(parts) != 2 or not all(parts):
            raise ConfigError(None, f"--set {item!r}: expected stage.field=value")
        data.setdefault(parts[0], {})
        if not isinstance(data[parts[0]], dict):
            raise ConfigError(None, f"--set {item!r}: {parts[0]!r} is not a stage")
        data[parts[0]][parts[1]] = yaml.safe_load(raw) if raw.strip() else ""
    return from_dict(RunConfig, data)


def save_config(cfg: Any, path: str | Path) -> None:
    """Write a config as YAML atomically.

    Through :func:`relags.atomic.atomic_write`: a unique ``.<name>.*.tmp`` beside the target,
    fsynced, then renamed, so two concurrent writers never share a temporary file and a killed one
    leaves only a name that :func:`relags.lock.remove_temp_files` sweeps. A file that already
    holds the same text is left alone (a cached rerun writes nothing).
    """
    from relags.atomic import atomic_write

    text = yaml.safe_dump(to_dict(cfg), sort_keys=False)  # encode first: a bad value leaves no file
    try:
        if Path(path).read_text(encoding="utf-8") == text:
            return
    except (OSError, UnicodeDecodeError):
        pass
    with atomic_write(path, "w") as fh:
        fh.write(text)


def field_help(cls: type) -> dict[str, str]:
    """``{field: help}`` of one stage config (for CLI help and docs)."""
    return {f.name: f.metadata.get("help", "") for f in fields(cls)}


def with_overrides(cfg: Any, **changes: Any) -> Any:
    """``dataclasses.replace`` re-exported for readability at call sites."""
    return replace(cfg, **changes)

