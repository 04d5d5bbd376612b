"""Slow, obviously-correct references for ``relags.annotations``: the predicate rule as a plain
loop, and a 3DSSG reader written from FORMATS.md's facts alone (as VL-SAT reads the subset)."""

from __future__ import annotations

import json
from pathlib import Path


def select_predicates_ref(names, scores, margin, k, vocabulary):
    """Rank by score (ties: stored order), keep the first k ranks within margin of the best,
    then drop ``none`` and names outside the vocabulary."""
    ranked = sorted(range(len(names)), key=lambda j: (-float(scores[j]), j))
    if not ranked:
        return []
    best = float(scores[ranked[0]])
    out = []
    for j in ranked[:k]:
        if float(scores[j]) >= best - margin and names[j] != "none" and names[j] in vocabulary:
            out.append((list(vocabulary).index(names[j]), names[j], float(scores[j])))
    return out


def read_3dssg_subset(folder: Path) -> dict[str, list[tuple[str, str, str]]]:
    """Scan -> (subject class, predicate, object class) triples, read the way 3DSSG tools read
    ``relationships.json``: ``relationships.txt`` beside it (27 lines, ``none`` first, no trailing
    newline) decodes each ``predicate_id``; ``objects`` keys are strings; splits are merged."""
    text = (folder / "relationships.txt").read_text()
    assert not text.endswith("\n"), "relationships.txt ends with a newline"
    predicates = text.split("\n")
    assert len(predicates) == 27 and predicates[0] == "none", predicates
    data = json.loads((folder / "relationships.json").read_text())
    out: dict[str, list] = {}
    for entry in data["scans"]:
        assert set(entry) == {"split", "objects", "relationships", "scan"}, sorted(entry)
        assert isinstance(entry["split"], int) and entry["split"] >= 1
        objects = {str(k): v for k, v in entry["objects"].items()}
        for s, o, pid, name in entry["relationships"]:
            assert isinstance(s, int) and isinstance(o, int) and isinstance(pid, int) and isinstance(name, str)
            assert predicates[pid] == name, (pid, name)
            assert name != "none"
            out.setdefault(entry["scan"], []).append((objects[str(s)], predicates[pid], objects[str(o)]))
    return out
