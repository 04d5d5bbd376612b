"""The embedded synthetic dataset: seeded indoor rooms with parts, in the real benchmarks' formats.

``generate_dataset(out, n_scenes, size, seed)`` writes (``relags synth OUT`` does the same)::

    OUT/manifest.yaml                                  dataset, size, seed, kind, encoder, scenes, config
    OUT/<scene>/                                       scenes are scene_000, scene_001, ...
      model/point_cloud/iteration_30000/point_cloud.ply  INRIA PLY (3DGS or 2DGS), surface splats first,
                                                       then free-space floaters, then hidden floaters
      model/cameras.json                               3DGS cameras (views frame_00000 ...)
      source/images/<view>.png                         RGB rendered by relags.render.rasterize
      source/sparse/0/{cameras,images,points3D}.txt    COLMAP text (points3D = 2000 surface centres)
      source/language_features/<view>_s.npy, _f.npy    LangSplat layout: (4, H, W) levels default, s, m, l
      gt/scene.json                                    room, reference view, objects (class, NYU40, box,
                                                       parts, subparts, primitives), floater and outlier counts
      gt/instances.npy                                 (N,) int32 object id as in objects.json (1 = floor,
                                                       2 = ceiling, 3..6 = walls, then objects); −1 floaters
      gt/parts.npy, gt/subparts.npy                    (N,) int32 scene-wide part / subpart ids; −1 floaters
      gt/floaters.npy                                  (N,) uint8 0 surface, 1 free-space low-opacity, 2 hidden
      gt/id_maps/<view>.npy                            (3, H, W) int16 rendered object / part / subpart ids (−1 none)
      gt/outliers.json                                 the outlier views: [{view, object, true, as}], share
      gt/3dssg/objects.json, relationships.json        3DSSG layout (relationships [s, o, predicate id, name]);
      gt/3dssg/relationships.txt                       the 27 predicates the ids index (none first, no final newline)
      gt/3dssg/labels.instances.annotated.v2.ply       every Gaussian centre with objectId globalId NYU40 (0 floaters)
      gt/scannet/<scene>_vh_clean_2.labels.ply         every Gaussian centre with NYU40 ``label`` (0 floaters)
      gt/lerf/label/<scene>/<view>.json + <view>.png   labelme objects [{category, bbox, segmentation}]
      gt/lerf/query_levels.json                        category -> "object" | "part"
      gt/scannetpp/queries.csv                         id, subject, predicate, object, subject_id, object_id,
                                                       disambiguates
      gt/scannetpp/query_labels.npy                    (Q, N) uint8 per Gaussian: 1 subject, 2 object, 0 other

Gaussians are index-aligned with every per-Gaussian file. Same seed, same bytes; the room layout
depends on (seed, scene index) only, so every size shows the same rooms.
"""

from __future__ import annotations

import dataclasses
import logging
import shutil
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml

from relags.synth import gt as gtw
from relags.synth.cameras import make_cameras
from relags.synth.gaussians import build_gaussians
from relags.synth.layout import layout_room
from relags.synth.masks import MaskDefects, features, make_masks, outlier_texts, text_table
from relags.synth.objects import CLASSES, library_names
from relags.synth.relations import derive_relations, object_geometry
from relags.datasets.base import SceneInputs, SceneRef, safe_join
from relags.errors import DatasetError, InputError

log = logging.getLogger(__name__)

DATASET = "synthetic"
SHELL = ("floor", "ceiling", "wall")


@dataclass(frozen=True)
class SizePreset:
    """Views, image size and approximate Gaussian count of one dataset size."""

    views: int
    width: int
    height: int
    gaussians: int


SIZES = {
    "tiny": SizePreset(8, 160, 120, 4000),
    "demo": SizePreset(24, 160, 120, 8000),
    "small": SizePreset(24, 320, 240, 30000),
    "medium": SizePreset(60, 640, 480, 200000),
    "large": SizePreset(200, 960, 720, 1000000),
}
"""The four sizes (mirrored in ``datasets/synthetic.yaml``)."""


@dataclass(frozen=True)
class SynthConfig:
    """Everything that shapes a synthetic scene besides the seed."""

    size: str = "tiny"
    kind: str = "3dgs"
    sh_degree: int = 3
    floater_fraction: float = 0.08
    """Share of floaters among all Gaussians."""
    hidden_share: float = 0.5
    """Share of the floaters hidden behind walls / inside solids (the rest: low opacity in free air)."""
    outlier_share: float = 0.1
    """Share of object-level masks of objects whose feature is another class's."""
    feature_noise: float = 0.35
    """Norm of the Gaussian noise added to each mask's text embedding before normalising."""
    n_objects: tuple[int, int] = (6, 20)
    """(min, max) objects per room besides floor, ceiling and walls."""
    encoder: str = "minilm"
    lerf_frames: int = 0
    """Evaluation frames per scene (0: max(2, views // 4), at most 8)."""
    lerf_min_area: float = 0.002
    defects: MaskDefects = field(default_factory=MaskDefects)

    def __post_init__(self) -> None:
        if self.size not in SIZES:
            raise InputError(None, f"unknown synthetic size {self.size!r} (known: {', '.join(SIZES)})")
        if self.kind not in ("3dgs", "2dgs"):
            raise InputError(None, f"kind must be 3dgs or 2dgs, got {self.kind!r}")
        if not 0 <= self.sh_degree <= 3:
            raise InputError(None, f"sh_degree must be 0..3, got {self.sh_degree}")
        if not 0 <= self.floater_fraction <= 0.5 or not 0 <= self.outlier_share <= 0.5:
            raise InputError(None, "floater_fraction and outlier_share must lie in [0, 0.5]")


def _names(room) -> dict:
    names = {"object": {}, "part": {}, "subpart": {}, "part_object": {}, "subpart_part": {}}
    gp = gs = 0
    for i, o in enumerate(room.objects):
        names["object"][i + 1] = o.cls
        for p in o.parts:
            names["part"][gp] = p.name
            names["part_object"][gp] = i + 1
            for s in p.subparts:
                names["subpart"][gs] = s.name
                names["subpart_part"][gs] = gp
                gs += 1
            gp += 1
    return names


def _render(scene, cams, labels):
    from relags.render import rasterize

    surf = scene.subset(np.flatnonzero(labels.floater == 0))  # surface splats come first: indices agree
    lut = np.stack([labels.instance, labels.part, labels.subpart])[:, : surf.n]
    for cam in cams:
        r = rasterize(surf, cam, color=True, dominant=True)
        rgb = np.clip(np.rint(r.color * 255), 0, 255).astype(np.uint8)
        dom = r.dominant_id
        ids = np.where(dom[None] >= 0, lut[:, np.maximum(dom, 0)], -1).astype(np.int32)
        yield cam, rgb, ids


@dataclass(frozen=True, eq=False)
class Built:
    """One scene in memory: room, Gaussians + labels, cameras, geometry, relations, names."""

    room: object
    scene: object
    labels: object
    cams: list
    geom: dict
    rels: list
    names: dict
    classes: list


def build_scene(seed: int, index: int, cfg: SynthConfig) -> Built:
    """Lay out scene ``index`` of ``seed`` and make its Gaussians, cameras and relations (nothing written)."""
    preset = SIZES[cfg.size]
    room = layout_room(np.random.default_rng([seed, index, 0]), cfg.n_objects)
    scene, labels = build_gaussians(room, np.random.default_rng([seed, index, 1]), preset.gaussians, cfg.kind, cfg.sh_degree,
                                    cfg.floater_fraction, cfg.hidden_share)  # fmt: skip
    cams = make_cameras(room, np.random.default_rng([seed, index, 2]), preset.views, preset.width, preset.height)
    geom = object_geometry(room)
    rels = derive_relations(room, geom, cams[0].viewmat)
    return Built(room, scene, labels, cams, geom, rels, _names(room), [o.cls for o in room.objects])


def _colors8(scene) -> np.ndarray:
    return np.clip(np.rint(scene.base_colors * 255), 0, 255).astype(np.uint8)


def _write_model(d: Path, b: Built) -> None:
    from relags.io import PointCloud, write_gaussians
    from relags.io.cameras import write_cameras_json
    from relags.io.colmap_write import write_colmap_text

    write_gaussians(b.scene, d / "model" / "point_cloud" / "iteration_30000" / "point_cloud.ply")
    write_cameras_json(b.cams, d / "model" / "cameras.json")
    (d / "source" / "sparse" / "0").mkdir(parents=True, exist_ok=True)
    surf = np.flatnonzero(b.labels.floater == 0)
    pick = surf[np.linspace(0, len(surf) - 1, min(2000, len(surf))).astype(int)]
    pts = PointCloud(xyz=b.scene.means[pick].astype(np.float64), colors=_colors8(b.scene)[pick])
    write_colmap_text(b.cams, d / "source" / "sparse" / "0", pts)


def _pick_outliers(vm, classes: list[str], k: int, rng: np.random.Generator, view: str):
    """Choose ``k`` of the view's object masks (shell excluded) and a wrong class for each."""
    elig = np.flatnonzero([g > 0 and classes[g - 1] not in SHELL for g in vm.l_object])
    chosen = np.sort(rng.choice(elig, size=min(max(k, 0), len(elig)), replace=False)) if len(elig) else elig
    pool = [c for c in CLASSES if c not in SHELL]
    fake, recs = [], []
    for c in chosen:
        true = classes[vm.l_object[c] - 1]
        others = [f for f in pool if f != true]
        fake.append(others[int(rng.integers(len(others)))])
        recs.append({"view": view, "mask": int(c), "object": int(vm.l_object[c]), "true": true, "as": fake[-1]})
    return len(elig), chosen, fake, recs


def _write_views(d: Path, name: str, b: Built, cfg: SynthConfig, rng: np.random.Generator) -> tuple[dict, list, int]:
    """Images, id maps, masks + features and LERF frames of every view; returns (levels, outliers, n object masks)."""
    from relags.encoders import get_encoder
    from relags.io.language import write_language_features

    enc = get_encoder(cfg.encoder)
    table = text_table(enc, library_names())
    views = len(b.cams)
    n_eval = cfg.lerf_frames or min(8, max(2, views // 4))
    eval_views = {b.cams[j].name for j in np.linspace(1, views - 1, n_eval).astype(int)}
    part_counts = {i + 1: len(o.parts) for i, o in enumerate(b.room.objects)}
    levels: dict[str, str] = {}
    outliers, n_lmasks = [], 0
    for cam, rgb, ids in _render(b.scene, b.cams, b.labels):
        gtw.write_png(d / "source" / "images" / f"{cam.name}.png", rgb)
        gtw.write_npy(d / "gt" / "id_maps" / f"{cam.name}.npy", ids.astype(np.int16))
        vm = make_masks(ids, b.names, rng, cfg.defects)
        n_elig = sum(1 for g in vm.l_object if g > 0 and b.classes[g - 1] not in SHELL)
        k = int(round(cfg.outlier_share * (n_lmasks + n_elig))) - len(outliers)  # error diffusion: exact share overall
        n_elig, chosen, fake, recs = _pick_outliers(vm, b.classes, k, rng, cam.name)
        n_lmasks += n_elig
        outliers += recs
        view = features(table, enc.dim, outlier_texts(vm, chosen, fake), vm.maps, vm.counts, rng, cfg.feature_noise, cam.name)
        write_language_features(d / "source" / "language_features", view)
        if cam.name in eval_views:
            objs, lev = gtw.lerf_frame(ids, b.names, part_counts, cfg.lerf_min_area)
            levels.update(lev)
            fdir = d / "gt" / "lerf" / "label" / name
            info = {"name": f"{cam.name}.png", "width": cam.width, "height": cam.height}
            gtw.write_json(fdir / f"{cam.name}.json", {"info": info, "objects": objs})
            shutil.copyfile(d / "source" / "images" / f"{cam.name}.png", fdir / f"{cam.name}.png")
    return levels, outliers, n_lmasks


def _write_gt(d: Path, name: str, seed: int, b: Built, cfg: SynthConfig, levels: dict, outliers: list, n_lmasks: int) -> None:
    gt = d / "gt"
    gtw.write_json(gt / "lerf" / "query_levels.json", dict(sorted(levels.items())))
    gtw.write_json(gt / "outliers.json", {"share": cfg.outlier_share, "object_masks": n_lmasks, "outliers": outliers})
    lab = b.labels
    for fname, arr in (("instances", lab.instance), ("parts", lab.part), ("subparts", lab.subpart), ("floaters", lab.floater)):
        gtw.write_npy(gt / f"{fname}.npy", arr)
    c8 = _colors8(b.scene)
    gtw.write_3dssg(gt, name, b.classes, b.rels, b.scene.means, c8, lab.instance)
    gtw.write_scannet(gt, name, b.classes, b.scene.means, c8, lab.instance)
    gtw.write_scannetpp(gt, b.classes, b.rels, lab.instance)
    gtw.write_json(gt / "scene.json", gtw.scene_json(name, cfg, seed, b.room, b.cams, b.geom, lab, len(outliers), n_lmasks))


def generate_scene(out: Path, name: str, seed: int, index: int, cfg: SynthConfig) -> Path:
    """Generate and write one scene folder ``out/name`` (replacing an old one); returns it."""
    t0 = time.perf_counter()
    b = build_scene(seed, index, cfg)
    t_build = time.perf_counter() - t0
    d = Path(out) / name
    if d.exists():
        shutil.rmtree(d)
    _write_model(d, b)
    t1 = time.perf_counter()
    levels, outliers, n_lmasks = _write_views(d, name, b, cfg, np.random.default_rng([seed, index, 3]))
    t_views = time.perf_counter() - t1
    _write_gt(d, name, seed, b, cfg, levels, outliers, n_lmasks)
    log.info("synthetic %s: %d Gaussians, %d views, %d objects, %d relations; %.2f s build, %.2f s views, %.2f s total",
             name, b.scene.n, len(b.cams), len(b.classes), len(b.rels), t_build, t_views, time.perf_counter() - t0)  # fmt: skip
    return d


def scene_name(i: int) -> str:
    return f"scene_{i:03d}"


def _worker_init() -> None:
    import numba

    numba.set_num_threads(1)  # one process per core: no oversubscription


def generate_dataset(out: str | Path, n_scenes: int = 1, size: str = "tiny", seed: int = 0, workers: int = 1,
                     **overrides) -> Path:  # fmt: skip
    """Write ``n_scenes`` synthetic scenes and ``manifest.yaml`` under ``out``.

    Args:
        out: the dataset root (created).
        n_scenes: number of scenes.
        size: ``tiny`` | ``small`` | ``medium`` | ``large``.
        seed: same seed, same bytes; another seed, other rooms.
        workers: scenes generated in parallel processes (each loads the encoder once); the bytes
            do not depend on it.
        **overrides: other :class:`SynthConfig` fields (``kind``, ``sh_degree``, ``floater_fraction``...).

    Returns:
        The dataset root.
    """
    cfg = SynthConfig(size=size, **overrides)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    names = [scene_name(i) for i in range(int(n_scenes))]
    if workers > 1 and len(names) > 1:
        import multiprocessing as mp
        from concurrent.futures import ProcessPoolExecutor

        ctx = mp.get_context("spawn")  # torch and numba threads do not survive fork
        with ProcessPoolExecutor(min(workers, len(names)), mp_context=ctx, initializer=_worker_init) as ex:
            list(ex.map(generate_scene, [out] * len(names), names, [int(seed)] * len(names), range(len(names)), [cfg] * len(names)))
    else:
        for i, n in enumerate(names):
            generate_scene(out, n, int(seed), i, cfg)
    conf = dataclasses.asdict(cfg)
    conf["n_objects"] = list(cfg.n_objects)
    manifest = {"dataset": DATASET, "format_version": 1, "size": size, "seed": int(seed), "kind": cfg.kind, "encoder": cfg.encoder,
                "n_scenes": len(names), "scenes": names, "config": conf}  # fmt: skip
    (out / "manifest.yaml").write_text(yaml.safe_dump(manifest, sort_keys=True), encoding="utf-8")
    return out


def read_manifest(root: str | Path) -> dict:
    """The dataset's ``manifest.yaml`` (validated)."""
    path = Path(root) / "manifest.yaml"
    if not path.is_file():
        raise DatasetError(path, "no synthetic manifest.yaml here (write one with `relags synth`)")
    try:
        m = yaml.safe_load(path.read_text(encoding="utf-8"))
    except yaml.YAMLError as e:
        raise DatasetError(path, f"not valid YAML: {e}") from None
    if not isinstance(m, dict) or m.get("dataset") != DATASET or not isinstance(m.get("scenes"), list):
        raise DatasetError(path, "not a synthetic manifest (needs dataset: synthetic and a scenes list)")
    return m


def list_scenes(root: str | Path, scenes=None) -> list[SceneRef]:
    """The scenes of a synthetic dataset root, optionally restricted to the names in ``scenes``."""
    root = Path(root)
    names = [str(s) for s in read_manifest(root)["scenes"]]
    if scenes is not None:
        unknown = sorted(set(scenes) - set(names))
        if unknown:
            raise DatasetError(root / "manifest.yaml", f"unknown scenes {', '.join(unknown)}")
        names = [n for n in names if n in set(scenes)]
    return [SceneRef(DATASET, n, root) for n in names]


GT_FILES = {
    "scene": "gt/scene.json", "instances": "gt/instances.npy", "parts": "gt/parts.npy", "subparts": "gt/subparts.npy",
    "floaters": "gt/floaters.npy", "id_maps": "gt/id_maps", "outliers": "gt/outliers.json",
    "3dssg_objects": "gt/3dssg/objects.json", "3dssg_relationships": "gt/3dssg/relationships.json",
    "3dssg_instances": "gt/3dssg/labels.instances.annotated.v2.ply", "lerf_labels": "gt/lerf/label",
    "lerf_query_levels": "gt/lerf/query_levels.json", "scannetpp_queries": "gt/scannetpp/queries.csv",
    "scannetpp_labels": "gt/scannetpp/query_labels.npy", "colmap": "source/sparse/0",
}  # fmt: skip
"""``SceneInputs.gt`` keys -> paths relative to the scene folder (plus ``scannet_labels``)."""


def load_inputs(ref: SceneRef) -> SceneInputs:
    """Paths of one synthetic scene's inputs and ground truth (every file checked to exist)."""
    d = safe_join(ref.root, ref.name)
    ply = d / "model" / "point_cloud" / "iteration_30000" / "point_cloud.ply"
    cams = d / "model" / "cameras.json"
    for p in (ply, cams):
        if not p.exists():
            raise DatasetError(p, f"synthetic scene {ref.name} is incomplete: file missing")
    gt = {k: d / v for k, v in GT_FILES.items()}
    gt["scannet_labels"] = d / "gt" / "scannet" / f"{ref.name}_vh_clean_2.labels.ply"
    missing = [k for k, p in gt.items() if not p.exists()]
    if missing:
        raise DatasetError(d / "gt", f"ground truth missing: {', '.join(sorted(missing))}")
    return SceneInputs(ref=ref, ply=ply, cameras=cams, language=d / "source" / "language_features", images=d / "source" / "images", gt=gt)
