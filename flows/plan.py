"""What a benchmark or annotate run will do: the (scene, variant) specs and how they split into tasks.

Planning is pure: it lists the scenes, parses each variant's config once into its
:class:`~flows.spec.SceneSpec`, and computes the stages' cache keys (reading manifests and hashing
inputs) to find which variants share stages (:func:`plan_segments`); it writes nothing.
"""

from __future__ import annotations

from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path
from typing import Mapping, Sequence

from flows.spec import SceneSpec
from relags.datasets.base import check_inside_root, check_relative, get_adapter
from relags.errors import InputError, one_line
from relags.manifest import stage_keys
from relags.stages import STAGE_NAMES


def scene_out(out: str | Path, dataset: str, scene: str, variant: str = "default") -> Path:
    """The artifact folder of one (scene, variant)."""
    base = Path(out) if variant == "default" else Path(out) / "variants" / variant
    return base / dataset / scene


def new_run_id() -> str:
    return datetime.now(timezone.utc).strftime("%Y%m%d-%H%M%S")


@dataclass(frozen=True)
class Failure:
    """One failed (scene, variant)."""

    dataset: str
    scene: str
    variant: str
    stage: str
    error: str
    reason: str


@dataclass(frozen=True)
class BenchmarkPlan:
    """What one benchmark run will do.

    Attributes:
        run_id: the run's id (its folder under ``<out>/runs``).
        out: output root.
        dataset: dataset name.
        root: dataset root.
        specs: one SceneSpec per (scene, variant).
        variants: the variants' overrides.
        failures: scenes whose inputs could not even be listed (stage 'load').
        named: the run id was given (``--run-id``), not made from the clock.
    """

    run_id: str
    out: Path
    dataset: str
    root: Path
    specs: tuple[SceneSpec, ...]
    variants: Mapping[str, tuple[str, ...]]
    failures: tuple[Failure, ...] = ()
    named: bool = False

    @property
    def run_dir(self) -> Path:
        return self.out / "runs" / self.run_id


def build_plan(
    dataset: str,
    root: str | Path,
    out: str | Path,
    scenes: Sequence[str] | None = None,
    variants: Mapping[str, tuple[str, ...]] | None = None,
    config: str | None = None,
    overrides: Sequence[str] = (),
    stages: Sequence[str] | None = None,
    run_id: str | None = None,
) -> BenchmarkPlan:
    """List the scenes and build one SceneSpec per (scene, variant).

    Args:
        dataset: adapter name (``relags.datasets.base.ADAPTERS``).
        root: dataset root.
        out: output root.
        scenes: scene names (all when None).
        variants: name -> overrides (``{"default": ()}`` when None).
        config: YAML config path.
        overrides: ``--set`` overrides applied before each variant's.
        stages: stages to run (all; ``evaluate`` is dropped for scenes without ground truth).
        run_id: the run's id (a UTC timestamp when None).
    """
    adapter = get_adapter(dataset)
    variants = dict(variants or {"default": ()})
    refs = adapter.list_scenes(Path(root), list(scenes) if scenes else None)
    manifest = Path(root) / "manifest.yaml"
    named_in = manifest if manifest.is_file() else root  # what the error names
    for ref in refs:  # names become folders under the output root too: none may climb out of it
        check_relative(ref.name, named_in, "scene name")
    specs, failures = [], []
    for ref in refs:
        try:
            inputs = check_inside_root(adapter.load_inputs(ref))
        except InputError as e:
            failures += [Failure(dataset, ref.name, v, "load", type(e).__name__, one_line(e)) for v in variants]
            continue
        names = tuple(stages or STAGE_NAMES)
        if not inputs.gt:
            names = tuple(n for n in names if n != "evaluate")
        donors: list[Path] = []
        for v, ov in variants.items():
            load_cfg = tuple(overrides) + tuple(ov)
            d = scene_out(out, dataset, ref.name, v)
            specs.append(SceneSpec(inputs, d, dataset, v, config, load_cfg, names, tuple(donors)))  # parses the config once
            donors.append(d)
    return BenchmarkPlan(run_id or new_run_id(), Path(out), dataset, Path(root), tuple(specs), variants, tuple(failures), run_id is not None)


def segments(stages: Sequence[str], cuts: set[str] | frozenset[str] = frozenset()) -> list[tuple[str, ...]]:
    """``stages`` split after every stage in ``cuts`` (stages other tasks wait for).

    >>> segments(("load", "prune", "hierarchy", "lift"), {"hierarchy"})
    [('load', 'prune', 'hierarchy'), ('lift',)]
    """
    out, cur = [], []
    for name in stages:
        cur.append(name)
        if name in cuts:
            out.append(tuple(cur))
            cur = []
    if cur:
        out.append(tuple(cur))
    return out


def _producers(plan: BenchmarkPlan) -> dict[int, dict[str, int]]:
    """spec index -> {stage: index of the earlier spec (same scene) that computes that stage with
    the same cache key}: the stage then waits for it and reuses its outputs."""
    first: dict[tuple[str, str, str], int] = {}
    out: dict[int, dict[str, int]] = {}
    for i, spec in enumerate(plan.specs):
        keys = stage_keys(spec.context())  # reads manifests and hashes inputs, writes nothing
        for st in spec.stages:
            j = first.setdefault((spec.scene, st, keys[st]), i)
            if j != i and st in plan.specs[j].stages:
                out.setdefault(i, {})[st] = j
    return out


def plan_segments(plan: BenchmarkPlan, export: bool = False) -> tuple[dict[int, list[tuple[str, ...]]], dict[int, dict[int, list[tuple[int, int]]]]]:
    """Split every (scene, variant) chain into as few tasks as its dependents allow.

    A chain is cut after the last stage that each later variant reuses from it (so that variant
    waits only for that part); ``export`` joins the last segment.

    Returns:
        (spec index -> its segments, spec index -> {segment index: [(donor spec, donor segment)]}).
    """
    producers = _producers(plan)
    # what spec i reuses from spec j is a prefix of j's chain (keys chain), so j is cut once per
    # dependent, after the last stage that dependent reuses
    by_donor: dict[int, dict[int, list[str]]] = {}
    for i, deps in producers.items():
        for st, j in deps.items():
            by_donor.setdefault(i, {}).setdefault(j, []).append(st)
    cuts: dict[int, set[str]] = {}
    for i, donors in by_donor.items():
        for j, sts in donors.items():
            cuts.setdefault(j, set()).add(max(sts, key=plan.specs[j].stages.index))
    parts = {}
    for i, spec in enumerate(plan.specs):
        parts[i] = segments(spec.stages, cuts.get(i, set()))
        if export:
            parts[i][-1] = parts[i][-1] + ("export",)
    waits: dict[int, dict[int, list[tuple[int, int]]]] = {}
    for i, donors in by_donor.items():
        where = {st: k for k, names in enumerate(parts[i]) for st in names}
        for j, sts in donors.items():
            last = max(sts, key=plan.specs[j].stages.index)
            kj = next(k for k, names in enumerate(parts[j]) if last in names)
            ki = min(where[st] for st in sts)  # i's first segment that needs j's outputs
            lst = waits.setdefault(i, {}).setdefault(ki, [])
            if (j, kj) not in lst:
                lst.append((j, kj))
    return parts, waits
