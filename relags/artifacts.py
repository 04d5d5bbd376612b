"""The artifact files: their Parquet schemas, the schema-checked atomic writes and the reads.

Every per-scene output is a Parquet file whose schema is fixed here (documented in
``docs/artifacts.md``) and whose file metadata (key ``relags``) carries the run's config hash, the
input hashes and, per stage that wrote or updated the file, that stage's cache key. Writes are
atomic: a temporary file in the same folder, flushed and fsynced, then renamed over the target, so
a killed run never leaves a half-written artifact (only, at worst, a ``.<name>.*.tmp`` that no
reader opens and :func:`relags.lock.remove_temp_files` deletes). ``manifest.json`` beside the files
(:mod:`relags.manifest`) records the config, hashes, package versions, status and per-stage timings.

Files: ``gaussians.parquet`` (one row per INPUT Gaussian), ``clusters.parquet`` (one row per
cluster and level), ``edges.parquet`` (one row per scene-graph edge), ``metrics.parquet`` (one row
per metric value) and ``timings.parquet`` (one row per stage); per run ``failures.parquet``.
"""

from __future__ import annotations

import json
import logging
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from relags.atomic import atomic_write
from relags.errors import InputError

log = logging.getLogger(__name__)

META_KEY = b"relags"


class ArtifactError(InputError):
    """A missing, unreadable or schema-violating artifact file."""


def _vec(n: int | None) -> pa.DataType:
    """fixed_size_list<float32>[n], or a variable list when n is None (n decided by the data)."""
    return pa.list_(pa.float32()) if n is None else pa.list_(pa.float32(), n)


@dataclass(frozen=True)
class Column:
    """One documented column of an artifact.

    Attributes:
        name: column name.
        type: Arrow type; a ``fixed_size_list`` whose size is ``None`` here takes its size from the
            data (feature and embedding dimensions depend on the encoder).
        doc: one-line meaning (rendered into docs/artifacts.md).
        required: whether every file must have it (optional columns may be absent, never renamed).
    """

    name: str
    type: pa.DataType
    doc: str
    required: bool = True
    vector: bool = False  # a float32 vector column of data-dependent fixed size


def _c(name: str, type_: pa.DataType, doc: str, required: bool = True) -> Column:
    return Column(name, type_, doc, required)


def _v(name: str, doc: str, size: int | None = None, required: bool = True) -> Column:
    return Column(name, _vec(size), doc, required, vector=size is None)


LEVELS = 3

SCHEMAS: dict[str, tuple[Column, ...]] = {
    "gaussians": (
        _c("gaussian_id", pa.int64(), "index of the Gaussian in the input PLY (0..N-1, every input row present)"),
        _c("kept", pa.bool_(), "kept by Maximum Weight Pruning (all true when pruning is off)"),
        _c("max_weight", pa.float32(), "max over views and pixels of the blending weight w = alpha * T"),
        *(
            _c(f"level_{i}", pa.int32(), f"cluster id at hierarchy level {i} (-1 for pruned Gaussians)", required=False)
            for i in range(1, LEVELS + 1)
        ),
    ),
    "clusters": (
        _c("level", pa.int32(), "hierarchy level 1..L (1 = finest: parts of parts, L = objects)"),
        _c("cluster_id", pa.int32(), "cluster id within its level, 0..M_l-1"),
        _c("parent_id", pa.int32(), "cluster id at level + 1 that contains this one (-1 at the top level)"),
        _c("n_gaussians", pa.int64(), "member Gaussians"),
        _v("centroid", "mean of the member centres (world units)", 3),
        _v("feature", "language feature: unit row, zeros when the cluster was never seen (D floats)"),
        _c("n_views", pa.int32(), "views that contributed a feature before ROFA"),
        _c("n_views_kept", pa.int32(), "views kept by ROFA (= n_views for the mean baseline)"),
        _c("rofa_cos", pa.float32(), "cosine of feature with the mean baseline's (1: ROFA kept all)", required=False),
        _v("obb_center", "oriented bounding box centre (after outlier removal)", 3, required=False),
        _v("obb_axes", "box axes: the 3x3 rotation R, row-major, columns = axes", 9, required=False),
        _v("obb_half_extents", "box HALF side lengths along the axes", 3, required=False),
    ),
    "edges": (
        _c("level", pa.int32(), "level of src and dst (top level = inter-object, lower = intra-object)"),
        _c("src", pa.int32(), "source cluster id at that level"),
        _c("dst", pa.int32(), "target cluster id at that level"),
        _v("geometry", "19-d edge descriptor (ALGORITHMS.md section 5)", 19),
        _v("embedding", "unit relation embedding compared by cosine with predicate texts (Dr floats)"),
        _c("predicates", pa.list_(pa.string()), "top-k predicate names, best first"),
        _c("scores", pa.list_(pa.float32()), "their cosine scores, same order"),
        _c("source", pa.string(), "'gnn' or 'llm'"),
    ),
    "metrics": (
        _c("dataset", pa.string(), "dataset name"),
        _c("scene", pa.string(), "scene name"),
        _c("task", pa.string(), "benchmark task, e.g. '3dssg', 'scannet_19', 'lerf_object', 'scannetpp'"),
        _c("metric", pa.string(), "metric name, e.g. 'object_recall', 'miou'"),
        _c("k", pa.float64(), "K of R@K or p of Recall@p% (NaN when the metric has none)"),
        _c("value", pa.float64(), "metric value (fractions in [0, 1]; NaN only when undefined for the scene, see note)"),
        _c("note", pa.string(), "why value is NaN (e.g. 'fewer than two GT objects: no object pairs'); null when defined",
           required=False),
        _c("variant", pa.string(), "benchmark variant name ('default' outside ablations)"),
        _c("config_hash", pa.string(), "config_hash of the run config that produced it"),
    ),
    "timings": (
        _c("stage", pa.string(), "stage name"),
        _c("seconds", pa.float64(), "wall time of the stage when it last ran, writing its artifacts included"),
        _c("peak_rss_mb", pa.float64(), "peak resident memory of the process during the stage, MiB"),
        _c("n_gaussians", pa.int64(), "input Gaussians"),
        _c("n_views", pa.int32(), "input views"),
        _c("dataset", pa.string(), "dataset (run-level timings only)", required=False),
        _c("scene", pa.string(), "scene (run-level timings only)", required=False),
        _c("variant", pa.string(), "variant (run-level timings only)", required=False),
    ),
    "failures": (
        _c("run_id", pa.string(), "benchmark run id"),
        _c("dataset", pa.string(), "dataset name"),
        _c("scene", pa.string(), "scene name"),
        _c("variant", pa.string(), "variant name"),
        _c("stage", pa.string(), "stage that failed ('load' for unreadable inputs)"),
        _c("error", pa.string(), "exception class name"),
        _c("reason", pa.string(), "one-line reason"),
    ),
}
"""Artifact name -> its columns, in file order."""


def _type_name(c: Column) -> str:
    if c.vector:
        return "fixed_size_list<float32>[D]"
    t = c.type
    if pa.types.is_fixed_size_list(t):
        return f"fixed_size_list<float32>[{t.list_size}]"
    if pa.types.is_list(t):
        return f"list<{'string' if pa.types.is_string(t.value_type) else 'float32'}>"
    return {"float": "float32", "double": "float64"}.get(str(t), str(t))


def schema_markdown() -> str:
    """The schemas as Markdown tables (what docs/artifacts.md shows; a test keeps them in step)."""
    parts = []
    for name, cols in SCHEMAS.items():
        parts.append(f"### `{name}.parquet`\n\n| column | type | required | meaning |\n|---|---|---|---|")
        parts += [f"| `{c.name}` | `{_type_name(c)}` | {'yes' if c.required else 'no'} | {c.doc} |" for c in cols]
        parts.append("")
    return "\n".join(parts)


def artifact_path(folder: str | Path, name: str) -> Path:
    """``folder/<name>.parquet``."""
    return Path(folder) / f"{name}.parquet"


def _is_missing(v: Any) -> bool:
    return v is None or (isinstance(v, float) and v != v)


def _to_arrow_column(values: pd.Series, col: Column, name: str) -> pa.Array:
    t = col.type
    if pa.types.is_list(t) or pa.types.is_fixed_size_list(t):
        if pa.types.is_string(t.value_type):
            return pa.array([list(map(str, v)) for v in values], type=t)
        missing = np.array([_is_missing(v) for v in values], bool)
        rows = [None if m else np.asarray(v, np.float32).ravel() for v, m in zip(values, missing)]
        present = [r for r in rows if r is not None]
        if pa.types.is_fixed_size_list(t):
            size = t.list_size
        else:
            if col.vector and not present:  # no rows (an edgeless graph): the dimension is unknown
                return pa.array([None] * len(rows), type=pa.list_(pa.float32()))
            size = present[0].size if present else 0
            if not col.vector:
                return pa.array([None if r is None else r.tolist() for r in rows], type=pa.list_(t.value_type))
        if any(r.size != size for r in present):
            raise ArtifactError(None, f"{name}.{col.name}: expected vectors of {size} floats")
        zero = np.zeros(size, np.float32)
        flat = np.concatenate([zero if r is None else r for r in rows]) if rows else np.zeros(0, np.float32)
        mask = pa.array(missing) if missing.any() else None
        return pa.FixedSizeListArray.from_arrays(pa.array(flat, pa.float32()), size, mask=mask)
    if t == pa.string() and not col.required:  # optional text (metrics.note): missing stays null
        return pa.array([None if _is_missing(v) else str(v) for v in values], type=t)
    arr = values.to_numpy() if t != pa.string() else values.astype(str).to_numpy(dtype=object)
    return pa.array(arr, type=t)


def to_table(name: str, df: pd.DataFrame) -> pa.Table:
    """Convert a frame to the artifact's Arrow table (column order and types as in ``SCHEMAS``).

    Raises:
        ArtifactError: a required column is missing or an unknown column is present.
    """
    cols = SCHEMAS[name]
    known = {c.name for c in cols}
    missing = [c.name for c in cols if c.required and c.name not in df.columns]
    extra = [c for c in df.columns if c not in known]
    if missing or extra:
        what = f"missing {missing}" if missing else f"unknown columns {extra}"
        raise ArtifactError(None, f"{name}.parquet: {what}")
    arrays, fields = [], []
    for c in cols:
        if c.name in df.columns:
            a = _to_arrow_column(df[c.name], c, name)
            arrays.append(a)
            fields.append(pa.field(c.name, a.type))
    return pa.Table.from_arrays(arrays, schema=pa.schema(fields))


def write_artifact(
    folder: str | Path,
    name: str,
    df: pd.DataFrame,
    meta: Mapping[str, Any] | None = None,
) -> Path:
    """Write ``df`` as ``folder/<name>.parquet`` atomically with ``meta`` in the file metadata.

    Args:
        folder: destination folder (created if needed).
        name: artifact name, a key of ``SCHEMAS``.
        df: the rows; vector columns hold one array per row.
        meta: JSON-serialisable provenance (config hash, input hashes, stage keys) stored under
            the ``relags`` metadata key. Keep it deterministic: the same inputs give the same bytes.

    Returns:
        The written path.
    """
    info = {"artifact": name, **(dict(meta) if meta else {})}
    return _write_table_atomic(to_table(name, df), artifact_path(folder, name), info)


def copy_artifact(src_folder: str | Path, dst_folder: str | Path, name: str, meta: Mapping[str, Any]) -> Path:
    """Copy ``src_folder/<name>.parquet`` to ``dst_folder`` atomically, with new ``relags`` metadata."""
    table = pq.read_table(artifact_path(src_folder, name))
    return _write_table_atomic(table, artifact_path(dst_folder, name), {"artifact": name, **dict(meta)})


def _write_table_atomic(table: pa.Table, path: Path, info: Mapping[str, Any]) -> Path:
    """Write ``table`` with ``info`` as its ``relags`` metadata through :func:`relags.atomic.atomic_write`."""
    table = table.replace_schema_metadata({META_KEY: json.dumps(info, sort_keys=True).encode()})
    with atomic_write(path, "wb") as fh:
        pq.write_table(table, fh, compression="zstd")
    return path


def read_meta(path: str | Path) -> dict[str, Any] | None:
    """The ``relags`` metadata of an artifact file, or None when it is absent or unreadable."""
    try:
        md = pq.read_schema(path).metadata or {}
    except (OSError, pa.ArrowInvalid):
        return None
    raw = md.get(META_KEY)
    return None if raw is None else json.loads(raw)


def _from_arrow(table: pa.Table) -> pd.DataFrame:
    out = {}
    for name in table.column_names:
        col = table.column(name).combine_chunks()
        t = col.type
        if pa.types.is_fixed_size_list(t):
            flat = col.values.to_numpy(zero_copy_only=False).reshape(len(col), t.list_size)
            rows = list(flat)
            if col.null_count:
                rows = [None if null else r for r, null in zip(rows, col.is_null().to_numpy(zero_copy_only=False))]
            out[name] = rows
        elif pa.types.is_list(t) and not pa.types.is_string(t.value_type):
            out[name] = [None if v is None else np.asarray(v, np.float32) for v in col.to_pylist()]
        else:
            out[name] = col.to_pandas() if not pa.types.is_list(t) else col.to_pylist()
    return pd.DataFrame(out)


def read_artifact(folder: str | Path, name: str, validate: bool = True) -> pd.DataFrame:
    """Read ``folder/<name>.parquet``; vector columns come back as one float32 array per row.

    Raises:
        ArtifactError: the file is missing, unreadable or lacks a required column.
    """
    path = artifact_path(folder, name)
    try:
        table = pq.read_table(path)
    except FileNotFoundError:
        raise ArtifactError(path, "artifact not found") from None
    except (OSError, pa.ArrowInvalid) as e:
        raise ArtifactError(path, f"unreadable Parquet: {e}") from None
    if validate:
        check_schema(name, table.schema, path)
    return _from_arrow(table)


def check_schema(name: str, schema: pa.Schema, path: str | Path | None = None) -> None:
    """Raise ArtifactError unless ``schema`` has the documented columns with their types."""
    where = path if path is not None else f"{name}.parquet"
    names = set(schema.names)
    for c in SCHEMAS[name]:
        if c.name not in names:
            if c.required:
                raise ArtifactError(where, f"missing column {c.name!r}")
            continue
        t = schema.field(c.name).type
        ok = t == c.type or (c.vector and (pa.types.is_fixed_size_list(t) or pa.types.is_list(t)) and t.value_type == pa.float32())
        if not ok:
            raise ArtifactError(where, f"column {c.name!r} has type {t}, expected {c.type}")
    extra = sorted(names - {c.name for c in SCHEMAS[name]})
    if extra:
        raise ArtifactError(where, f"unknown columns {extra}")


def artifact_has_stage(folder: str | Path, name: str, stage: str, key: str) -> bool:
    """Whether ``folder/<name>.parquet`` exists and records ``stage`` with cache key ``key``."""
    meta = read_meta(artifact_path(folder, name))
    return bool(meta) and meta.get("stages", {}).get(stage) == key
