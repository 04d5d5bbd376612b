"""Per ablation: does ours move the way the paper's does, and where not, why (from the run's data).

:func:`ablation_verdicts` gives one row per ablation present in a run: ``moves like the paper``
(``yes``: every metric the paper ablated moves its way; ``partly (k/n)``; ``no``), ``evidence``
(what the switch did in this run, read from the ``diagnostics`` task and the query counts of
:mod:`relags.eval.benchmarks`) and ``reason`` for what did not move alike: the cells that disagree
and, where the data says so, why (e.g. ROFA rejected no view because no cluster had enough views
for τ_lang to reject one). Nothing here is prose about a result: every number is read from the
metrics.
"""

from __future__ import annotations

import math

import pandas as pd

from relags.report.ablation import ABLATIONS, FLAT, ablation_deltas
from relags.report.tables import scene_means

COLUMNS = ["ablation", "moves like the paper", "evidence", "reason"]


def _diag(means: pd.DataFrame, variant: str, metric: str, task: str = "diagnostics") -> float:
    """Scene mean (or, for counts, the scene mean as well) of one diagnostics metric; NaN when absent."""
    r = means[(means["variant"] == variant) & (means["task"] == task) & (means["metric"] == metric)]
    return float(r["value"].iloc[0]) if len(r) else math.nan


def _num(v: float, digits: int = 0) -> str:
    if v != v:
        return "n/a"
    return f"{v:.{digits}f}"


def _rofa_evidence(means: pd.DataFrame, variant: str, tau: float | None) -> str:
    from relags.eval.diagnostics import min_views_to_reject

    rej = _diag(means, variant, "rofa_rejected_views")
    if rej != rej:
        return f"{variant}: no ROFA diagnostics in this run"
    views, changed = _diag(means, variant, "rofa_views"), _diag(means, variant, "rofa_changed_clusters")
    text = f"{variant}: ROFA rejected {_num(rej, 1)} of {_num(views, 1)} (cluster, view) features per scene"
    if rej > 0:
        fc = _diag(means, variant, "rofa_feature_change")
        return text + f", which changed {_num(changed, 1)} clusters' features (mean 1 − cos to the mean baseline there {_num(fc, 4)})"
    rejectable, most = _diag(means, variant, "rofa_rejectable_clusters"), _diag(means, variant, "rofa_max_views")
    if tau is None:
        return text
    n_min = min_views_to_reject(tau)
    return text + (f": at τ_lang = {tau:g} a view can only be rejected from a cluster seen in ≥ {n_min} views "
                   f"((n − 1)/√n > τ); {_num(rejectable, 1)} clusters per scene had that many "
                   f"(most views of any cluster: {_num(most, 1)})")  # fmt: skip


def _tau(variant: str) -> float | None:
    if variant.startswith("tau_lang_"):
        try:
            return float(variant.rsplit("_", 1)[1])
        except ValueError:
            return None
    return 3.0 if variant == "default" or variant.startswith(("tau_contrib_", "mwp_")) else None


def _evidence(title: str, means: pd.DataFrame, variants: list[str]) -> str:
    """What the switch did in this run, from the diagnostics and query counts."""
    if title.startswith("ROFA"):
        return _rofa_evidence(means, "default", 3.0)
    if title.startswith("τ_lang"):
        return "; ".join(_rofa_evidence(means, v, _tau(v)) for v in ["default", *variants])
    if title.startswith(("MWP", "τ_contrib")):
        kept = {v: _num(100 * _diag(means, v, "kept_fraction"), 1) for v in ["default", *variants]}
        return "; ".join(f"{v} keeps {k} % of the Gaussians" for v, k in kept.items())
    if title.startswith("Multi-hierarchy"):
        n = _diag(means, "default", "n_queries", "lerf_part")
        below = _diag(means, "default", "n_below_top", "lerf_part")
        return (f"part queries per scene {_num(n, 1)}; the tree search answered {_num(below, 1)} of them below "
                "the top level (where it does not, both searches return the same clusters)")
    if title.startswith("Relation guidance"):
        out = []
        for task, what in (("scannetpp", "all queries"), ("scannetpp_dup", "queries with a duplicated subject class")):
            n, fb = _diag(means, "default", "n_queries", task), _diag(means, "default", "n_fallback", task)
            if n == n:
                out.append(f"{what}: {_num(n, 1)} per scene, the triplet search's best pair was a fallback "
                           f"(its relation below chance, or for triplet_rank 'paper' below the thresholds) in {_num(fb, 1)}")  # fmt: skip
        return "; ".join(out) or "no relation queries in this run"
    return ""


def _disagreements(rows: pd.DataFrame) -> list[str]:
    out = []
    for r in rows[rows["agrees"].notna() & ~rows["agrees"].astype(bool)].itertuples():
        if r.ours == "none":
            d = f"|Δ| = {abs(r.delta):.4f} < {FLAT}"
            out.append(f"{r.variant} {r.label} unchanged ({d}; paper {r.paper_delta:+.3f})")
        else:
            out.append(f"{r.variant} {r.label} {r.delta:+.3f} against the paper's {r.paper_delta:+.3f}")
    return out


def _why(title: str, means: pd.DataFrame, rows: pd.DataFrame) -> str:
    """A data-derived cause for a disagreement, where the diagnostics identify one."""
    bad = rows[rows["agrees"].notna() & ~rows["agrees"].astype(bool)]
    if title.startswith(("ROFA", "τ_lang")):
        same = []
        base = _diag(means, "default", "rofa_rejected_views")
        for v in sorted(set(bad["variant"])):
            rej = _diag(means, v, "rofa_rejected_views")
            if v == "rofa_off" and base == 0:
                same.append("ROFA rejected 0 views in the default run, so ROFA on and off give the same features")
            elif v != "rofa_off" and rej == base:
                same.append(f"{v} rejected the same number of views as τ_lang = 3 ({_num(rej, 1)} per scene)")
            elif (bad[bad["variant"] == v]["ours"] == "none").all():
                w = "default" if v == "rofa_off" else v  # the run in which ROFA changed features
                fc = _diag(means, w, "rofa_feature_change")
                rej_w = _num(_diag(means, w, "rofa_rejected_views"), 1)
                same.append(f"{v}: the features ROFA changed ({w}: {rej_w} views rejected, mean 1 − cos "
                            f"{_num(fc, 4)}) moved no judged metric by {FLAT} or more")
        return "; ".join(same)
    if title.startswith("Multi-hierarchy"):
        if _diag(means, "default", "n_below_top", "lerf_part") == 0:
            return "the tree search never descended below the top level for a part query"
        pm = _diag(means, "default", "part_match_iou")
        if pm == pm:
            return (f"the level-2 clusters match the ground-truth parts with mean best-match IoU {pm:.3f}: "
                    "where that is low, descending lands on clusters that are not the queried part")  # fmt: skip
    if title.startswith("Relation guidance"):
        n = _diag(means, "default", "n_queries", "scannetpp_dup")
        fb = _diag(means, "default", "n_fallback", "scannetpp_dup")
        if n == n and fb == n and n > 0:
            return "every duplicate query's best pair was a fallback: no relation beat chance (or, for triplet_rank 'paper', passed the thresholds)"
    return ""


def ablation_verdicts(metrics: pd.DataFrame) -> pd.DataFrame:
    """One row per ablation present: moves like the paper (yes / partly (k/n) / no / not judged),
    evidence and, where it does not, the reason (:data:`COLUMNS`)."""
    d = ablation_deltas(metrics)
    means = scene_means(metrics)
    out = []
    for title, variants in ABLATIONS:
        rows = d[d["ablation"] == title]
        if rows.empty:
            continue
        judged = rows[rows["agrees"].notna()]
        agree = int(judged["agrees"].astype(bool).sum())
        if judged.empty:
            verdict = "not judged (the paper did not ablate these metrics)"
        elif agree == len(judged):
            verdict = "yes"
        else:
            verdict = f"partly ({agree}/{len(judged)})" if agree else "no"
        own = [v for v in variants if v != "default" and v in set(rows["variant"])]
        reason = ""
        if verdict != "yes" and not judged.empty:
            reason = "; ".join(x for x in (_why(title, means, rows), *_disagreements(rows)) if x)
        ev = _evidence(title, means, own)
        out.append({"ablation": title, "moves like the paper": verdict, "evidence": ev, "reason": reason})
    return pd.DataFrame(out, columns=COLUMNS)


def diagnostics_table(metrics: pd.DataFrame) -> pd.DataFrame:
    """Rows = variants, columns = the ``diagnostics`` metrics (scene means): what MWP and ROFA did."""
    from relags.eval.diagnostics import TASK

    m = scene_means(metrics)
    m = m[m["task"] == TASK]
    if m.empty:
        return pd.DataFrame()
    order: dict[str, int] = {}
    for v in ["default", *[v for _, vs in ABLATIONS for v in vs]]:
        order.setdefault(v, len(order))
    t = m.pivot_table(index="variant", columns="metric", values="value", aggfunc="first", dropna=False)
    t = t.reset_index().sort_values("variant", key=lambda s: s.map(lambda v: order.get(v, 99)), kind="stable")
    t.columns.name = None
    return t.reset_index(drop=True)
