"""Published label vocabularies: the 27 3DSSG predicates, the 160 3DSSG classes, ScanNet's NYU40.

The files live in the project's ``datasets/vocab/`` folder (copies of the published lists); where
that folder is absent (an installed wheel), ``../shared/data/vocab`` beside the project is used.

>>> predicates()[0], predicates()[15]
('none', 'standing on')
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from pathlib import Path

from relags.errors import DatasetError

_PKG_ROOT = Path(__file__).resolve().parents[2]
_CANDIDATES = (_PKG_ROOT / "datasets" / "vocab", _PKG_ROOT.parent / "shared" / "data" / "vocab")


def vocab_dir() -> Path:
    """The folder holding the vocabulary files (project ``datasets/vocab`` first)."""
    for d in _CANDIDATES:
        if (d / "3dssg_predicates.txt").is_file():
            return d
    raise DatasetError(_CANDIDATES[0], "vocabulary folder not found (nor ../shared/data/vocab)")


def _lines(name: str) -> tuple[str, ...]:
    path = vocab_dir() / name
    if not path.is_file():
        raise DatasetError(path, "vocabulary file is missing")
    return tuple(ln.strip() for ln in path.read_text(encoding="utf-8").splitlines() if ln.strip())


@functools.lru_cache(maxsize=1)
def predicates() -> tuple[str, ...]:
    """The 27 3DSSG predicates; index = line − 1, 0 = ``none``."""
    p = _lines("3dssg_predicates.txt")
    if len(p) != 27 or p[0] != "none":
        raise DatasetError(vocab_dir() / "3dssg_predicates.txt", f"expected 27 predicates starting with 'none', got {len(p)}")
    return p


@functools.lru_cache(maxsize=1)
def classes160() -> tuple[str, ...]:
    """The 160 3DSSG / 3RScan object classes (alphabetical)."""
    c = _lines("3dssg_classes160.txt")
    if len(c) != 160:
        raise DatasetError(vocab_dir() / "3dssg_classes160.txt", f"expected 160 classes, got {len(c)}")
    return c


@dataclass(frozen=True)
class Nyu40:
    """ScanNet's NYU40 label set and its evaluation subsets.

    Attributes:
        names: id -> name for ids 1..40.
        subsets: ``{"in19": ids, "in15": ids, "in10": ids}``.
    """

    names: dict[int, str]
    subsets: dict[str, tuple[int, ...]]

    def id_of(self, name: str) -> int:
        """The NYU40 id of ``name``."""
        for k, v in self.names.items():
            if v == name:
                return k
        raise KeyError(name)


@functools.lru_cache(maxsize=1)
def nyu40() -> Nyu40:
    """The NYU40 table of ``scannet_nyu40.tsv``."""
    path = vocab_dir() / "scannet_nyu40.tsv"
    rows = [ln.split("\t") for ln in _lines("scannet_nyu40.tsv")]
    head, body = rows[0], rows[1:]
    if head[:2] != ["id", "name"] or len(body) != 40:
        raise DatasetError(path, f"expected a header 'id name ...' and 40 rows, got {len(body)} rows")
    names = {int(r[0]): r[1] for r in body}
    subsets = {h: tuple(int(r[0]) for r in body if r[j] == "1") for j, h in enumerate(head) if j >= 2}
    return Nyu40(names=names, subsets=subsets)


def predicate_id(name: str) -> int:
    """Index of a predicate name in :func:`predicates`."""
    return predicates().index(name)
