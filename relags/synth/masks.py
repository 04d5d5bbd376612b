"""SAM-like masks at LangSplat's four levels, with realistic defects, and their "CLIP" features.

From a view's ground-truth object / part / subpart id maps (rendered dominant Gaussians):

- level l (object) = the object map after boundary jitter, view-inconsistent splits (a mask cut
  in two along a random line through its centroid), merges of adjacent masks and misses of small
  masks; level m (part) = the part map, jittered, intersected with the final l masks (so every m
  mask lies inside one l mask), then split / merged within its l mask / missed; level s
  (subpart) likewise inside m; ``default`` takes, per l mask, either that mask or its m masks.
- Each mask's text is the majority ground-truth name under it (class, part or subpart name); its
  feature is ``unit(encode(text) + noise · g / √D)``, g standard normal. OUTLIER views: a chosen
  share of the object-level masks of objects (floor, ceiling and walls excluded) take another
  class's name, and so do all masks nested in them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from relags.scene import ViewLanguage


@dataclass(frozen=True)
class MaskDefects:
    """Defect rates of the synthetic SAM masks."""

    jitter_prob: float = 0.5
    """Probability that a boundary pixel takes a neighbour's label, per jitter pass."""
    jitter_passes: int = 1
    """Jitter passes per 160 px of image width."""
    split_prob: float = 0.06
    """Probability that a mask (≥ 60 px) is split in two in a view."""
    merge_prob: float = 0.04
    """Probability that a pair of adjacent masks is merged in a view."""
    miss_area: float = 0.003
    """Masks below this fraction of the image are missed with ``miss_prob``."""
    miss_prob: float = 0.5
    min_pixels: int = 4
    """Masks below this many pixels are always dropped."""


def _relabel(lab: np.ndarray) -> tuple[np.ndarray, int]:
    """Labels renumbered 0..n−1 in increasing order of the old labels (−1 stays −1)."""
    if not (lab >= 0).any():
        return np.full(lab.shape, -1, np.int64), 0
    present = np.bincount(lab[lab >= 0].ravel()) > 0
    new = np.cumsum(present) - 1
    return np.where(lab >= 0, new[np.maximum(lab, 0)], -1), int(present.sum())


def jitter(lab: np.ndarray, rng: np.random.Generator, prob: float, passes: int) -> np.ndarray:
    """Boundary jitter: each pass, pixels whose random 4-neighbour differs take its label with ``prob``."""
    lab = lab.copy()
    for _ in range(passes):
        p = np.pad(lab, 1, mode="edge")
        nb = np.stack([p[:-2, 1:-1], p[2:, 1:-1], p[1:-1, :-2], p[1:-1, 2:]])  # [4, H, W]
        pick = rng.integers(0, 4, lab.shape)
        cand = np.take_along_axis(nb, pick[None], 0)[0]
        flip = (cand != lab) & (rng.random(lab.shape) < prob)
        lab = np.where(flip, cand, lab)
    return lab


def split(lab: np.ndarray, n: int, rng: np.random.Generator, prob: float) -> tuple[np.ndarray, int]:
    """Cut chosen masks in two along a random line through their centroid (labels 0..n−1 in, contiguous out)."""
    chosen = np.flatnonzero(rng.random(n) < prob)
    if not len(chosen):
        return lab, n
    lab = lab.copy()
    slices = ndimage.find_objects(lab + 1, max_label=n)
    nxt = n
    for k in chosen:
        sl = slices[k]
        if sl is None:
            continue
        sub = lab[sl]
        m = sub == k
        if m.sum() < 60:
            continue
        yy, xx = np.nonzero(m)
        th = rng.uniform(0, np.pi)
        side = (xx - xx.mean()) * np.cos(th) + (yy - yy.mean()) * np.sin(th) > 0
        if side.all() or not side.any():
            continue
        sub[yy[side], xx[side]] = nxt
        nxt += 1
    return _relabel(lab)


def merge(lab: np.ndarray, n: int, rng: np.random.Generator, prob: float, parent: np.ndarray | None = None) -> tuple[np.ndarray, int]:
    """Merge random pairs of 4-adjacent masks (only pairs inside the same ``parent`` mask)."""
    pairs = []
    for sa, sb in (((slice(None), slice(None, -1)), (slice(None), slice(1, None))), ((slice(None, -1),), (slice(1, None),))):
        a, b = lab[sa], lab[sb]
        ok = (a >= 0) & (b >= 0) & (a != b)
        if parent is not None:
            ok &= parent[sa] == parent[sb]
        pairs.append(np.stack([np.minimum(a, b)[ok], np.maximum(a, b)[ok]], 1))
    big = np.int64(n + 1)
    key = np.unique(np.concatenate([p[:, 0].astype(np.int64) * big + p[:, 1] for p in pairs]))
    pr = np.stack([key // big, key % big], 1)
    pr = pr[rng.random(len(pr)) < prob]
    if not len(pr):
        return lab, n
    root = np.arange(n)

    def find(x):
        while root[x] != x:
            x = root[x]
        return x

    for a, b in pr:
        ra, rb = find(a), find(b)
        if ra != rb:
            root[max(ra, rb)] = min(ra, rb)
    final = np.array([find(x) for x in range(n)])
    return _relabel(np.where(lab >= 0, final[np.maximum(lab, 0)], -1))


def miss(lab: np.ndarray, n: int, rng: np.random.Generator, d: MaskDefects) -> tuple[np.ndarray, int]:
    """Drop tiny masks always and small ones with probability ``miss_prob``."""
    area = np.bincount(lab[lab >= 0], minlength=n)
    drop = (area < d.min_pixels) | ((area < d.miss_area * lab.size) & (rng.random(n) < d.miss_prob))
    if not drop.any():
        return lab, n
    return _relabel(np.where((lab >= 0) & ~drop[np.maximum(lab, 0)], lab, -1))


def majority(lab: np.ndarray, n: int, gt: np.ndarray) -> np.ndarray:
    """(n,) the most frequent ground-truth id under each mask (−1 if only unlabelled pixels)."""
    ok = (lab >= 0) & (gt >= 0)
    out = np.full(n, -1, np.int64)
    if not ok.any():
        return out
    base = int(gt.max()) + 1
    if n * base <= 1 << 22:  # dense histogram; argmax takes the smallest id on ties
        hist = np.bincount(lab[ok].astype(np.int64) * base + gt[ok], minlength=n * base).reshape(n, base)
        seen = hist.max(1) > 0
        out[seen] = hist[seen].argmax(1)
        return out
    key, cnt = np.unique(lab[ok].astype(np.int64) * base + gt[ok], return_counts=True)
    m, g = key // base, key % base
    order = np.lexsort((-cnt, m))
    m, g = m[order], g[order]
    first = np.r_[True, m[1:] != m[:-1]]
    out[m[first]] = g[first]
    return out


def _level(gt: np.ndarray, parent: np.ndarray | None, rng, d: MaskDefects, passes: int):
    j = gt_j = jitter(gt, rng, d.jitter_prob, passes)
    if parent is not None:
        j = np.where((parent >= 0) & (j >= 0), parent * (int(gt.max()) + 2) + j, -1)
    lab, n = _relabel(j)
    lab, n = split(lab, n, rng, d.split_prob)
    lab, n = merge(lab, n, rng, d.merge_prob, parent)
    lab, n = miss(lab, n, rng, d)
    src = gt_j if parent is None else np.where(j >= 0, j % (int(gt.max()) + 2), -1)
    return lab, n, majority(lab, n, src), src


@dataclass(frozen=True, eq=False)
class ViewMasks:
    """One view's masks before features: per level (default, s, m, l) a local label map, its mask
    count and each mask's ground-truth id (object id for default/l ... see ``source``)."""

    maps: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]
    counts: tuple[int, int, int, int]
    texts: tuple[list[str], list[str], list[str], list[str]]
    l_object: np.ndarray  # (K_l,) ground-truth object id of each l mask


def adopt(child: np.ndarray, nc: int, src: np.ndarray, parent: np.ndarray, owner: np.ndarray,
          parent_src: np.ndarray, share: float = 0.1) -> tuple[np.ndarray, int, np.ndarray]:
    """Fold "orphan" child masks into a sibling.

    A parent mask REPRESENTS the ground-truth labels covering at least ``share`` of it (one
    object, or two after a merge). A child mask whose label belongs to a parent it does not
    represent is an orphan (a sliver of the wall's part inside the table's object mask, left by
    the parent's boundary jitter); it joins the largest non-orphan sibling inside the same parent
    mask, or is dropped when there is none.

    Args:
        child: (H, W) child masks 0..nc−1 (−1 none), each inside one ``parent`` mask.
        src: (nc,) ground-truth label of each child mask.
        parent: (H, W) parent masks.
        owner: (nc,) ground-truth parent label of each child's label.
        parent_src: (H, W) the (jittered) ground-truth labels the parent masks were made from.

    Returns:
        The new child map, its mask count and each mask's ground-truth label.
    """
    par = majority(child, nc, parent)
    ok = (parent >= 0) & (parent_src >= 0)
    base = int(parent_src.max()) + 2
    key, cnt = np.unique(parent[ok].astype(np.int64) * base + parent_src[ok], return_counts=True)
    area = np.bincount(parent[parent >= 0], minlength=int(parent.max()) + 1)
    rep = set((key[cnt >= share * area[key // base]]).tolist())
    bad = np.array([p < 0 or int(p) * base + int(o) not in rep for p, o in zip(par, owner)], bool)
    if not bad.any():
        return child, nc, src
    carea = np.bincount(child[child >= 0], minlength=nc)
    target = np.arange(nc)
    for k in np.flatnonzero(bad):
        sib = np.flatnonzero(~bad & (par == par[k]))
        target[k] = sib[np.argmax(carea[sib])] if len(sib) else -1
    kept = np.unique(target[target >= 0])
    lab, n = _relabel(np.where(child >= 0, target[np.maximum(child, 0)], -1))
    return lab, n, src[kept]


def make_masks(ids: np.ndarray, names: dict, rng: np.random.Generator, d: MaskDefects) -> ViewMasks:
    """Masks of one view.

    Args:
        ids: (3, H, W) int ground-truth object / part / subpart ids (−1 none).
        names: ``{"object": {id: class}, "part": {id: name}, "subpart": {id: name},
            "part_object": {part id: object id}, "subpart_part": {subpart id: part id}}``.
        rng: generator.
        d: defect rates.
    """
    passes = max(1, int(round(d.jitter_passes * ids.shape[2] / 160)))
    L, nl, lo, Lsrc = _level(ids[0], None, rng, d, passes)
    M, nm, mo, Msrc = _level(ids[1], L, rng, d, passes)
    own = np.array([names["part_object"].get(int(g), -2) for g in mo], np.int64)
    M, nm, mo = adopt(M, nm, mo, L, own, Lsrc)
    S, ns, so, _ = _level(ids[2], M, rng, d, passes)
    own = np.array([names["subpart_part"].get(int(g), -2) for g in so], np.int64)
    S, ns, so = adopt(S, ns, so, M, own, np.where(M >= 0, Msrc, -1))
    t_l = [names["object"].get(int(g), "object") for g in lo]
    t_m = [names["part"].get(int(g), "object") for g in mo]
    t_s = [names["subpart"].get(int(g), "object") for g in so]
    use_l = rng.random(nl) < 0.5
    m_parent = majority(M, nm, L)
    keep_m = ~use_l[np.maximum(m_parent, 0)] & (m_parent >= 0)
    Dm = np.where(L >= 0, np.where(use_l[np.maximum(L, 0)], L, -1), -1)
    Dm = np.where((Dm < 0) & (M >= 0) & keep_m[np.maximum(M, 0)], nl + M, Dm)
    Dm = np.where(L >= 0, Dm, -1)
    Dl, nd = _relabel(Dm)
    src = majority(Dl, nd, Dm)
    t_d = [t_l[g] if g < nl else t_m[g - nl] for g in src]
    return ViewMasks((Dl, S, M, L), (nd, ns, nm, nl), (t_d, t_s, t_m, t_l), lo)


def outlier_texts(vm: ViewMasks, chosen: np.ndarray, fake: list[str]) -> tuple[list[str], ...]:
    """The four levels' texts with the chosen l masks (and every mask inside them) renamed."""
    Dl, S, M, L = vm.maps
    texts = [list(t) for t in vm.texts]
    for k, name in zip(chosen, fake):
        region = L == k
        texts[3][k] = name
        for lev, lab in ((0, Dl), (1, S), (2, M)):
            for j in np.unique(lab[region & (lab >= 0)]):
                texts[lev][int(j)] = name
    return tuple(texts)


_TABLES: dict[str, dict[str, np.ndarray]] = {}


def text_table(encoder, names) -> dict[str, np.ndarray]:
    """Embeddings of ``names`` computed once per process in ONE sorted batch with one torch thread.

    Transformer outputs differ in the last bits with the batch they are computed in and with
    torch's thread count; a fixed batch and thread count make the features — and so the written
    bytes — independent of which scenes a process generated before and of the machine's cores.
    (Strings another caller already encoded in this process come from the encoder's memo.)
    """
    table = _TABLES.setdefault(encoder.name, {})
    todo = sorted(set(names) - set(table))
    if todo:
        try:
            import torch

            threads = torch.get_num_threads()
            torch.set_num_threads(1)
        except ImportError:  # a non-torch encoder
            torch = None
        try:
            table.update(zip(todo, encoder.encode(todo)))
        finally:
            if torch is not None:
                torch.set_num_threads(threads)
    return table


def features(table: dict[str, np.ndarray], dim: int, texts: tuple[list[str], ...], maps, counts, rng: np.random.Generator,
             noise: float, name: str) -> ViewLanguage:  # fmt: skip
    """A :class:`ViewLanguage` with GLOBAL indices and noisy unit features of the four levels' texts.

    Args:
        table: text -> (D,) clean unit embedding (:func:`text_table`).
        dim: D.
        texts: per level (default, s, m, l) the text of each mask.
        maps, counts: per level the local label maps and mask counts.
        rng: noise source.
        noise: norm of the added Gaussian noise.
        name: the view's image name.
    """
    flat = [t for lev in texts for t in lev]
    clean = np.stack([table[t] for t in flat]).astype(np.float32) if flat else np.zeros((0, dim), np.float32)
    g = rng.normal(0, 1, clean.shape) * (noise / np.sqrt(max(clean.shape[1], 1)))
    f = clean + g
    f = (f / np.maximum(np.linalg.norm(f, axis=1, keepdims=True), 1e-12)).astype(np.float32)
    off = np.cumsum([0, *counts[:-1]])
    seg = np.stack([np.where(m >= 0, m + o, -1) for m, o in zip(maps, off)]).astype(np.int32)
    return ViewLanguage(seg=seg, features=f, name=name)
