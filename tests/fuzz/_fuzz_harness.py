"""The fuzz suite's oracle and mutators.

:func:`check` runs one reader on one mutated input and enforces the contract every reader of
relags has on bad input:

- it returns a value (then the test validates it: shapes, finiteness, ranges) or raises an
  :class:`relags.errors.InputError` whose message is ONE line naming the mutated file;
- any other exception, or a Python/numpy warning (warnings are errors here: a RuntimeWarning
  means unvalidated data reached arithmetic), fails the case;
- it allocates at most ``ALLOC_FACTOR × (bytes of the input files) + ALLOC_CONST`` at peak
  (tracemalloc, which sees numpy's buffers) — a header that declares a huge count must be
  rejected before anything proportional to that count is allocated;
- it returns within ``TIME_LIMIT_S`` (SIGALRM interrupts a hang, so a hang fails the case
  instead of stalling the suite).

Mutators are hypothesis strategies over a seed's bytes or parsed JSON value.
"""

from __future__ import annotations

import collections
import contextlib
import json
import math
import re
import signal
import struct
import time
import tracemalloc
import warnings
from pathlib import Path
from typing import Any, Callable, Sequence

from hypothesis import settings
from hypothesis import strategies as st

from relags.errors import InputError

ALLOC_FACTOR = 12
"""Peak bytes allowed per input byte. The largest honest ratio is an ASCII PLY read (a float64
table per value, then the structured array, then the activated float32 arrays); binary readers
stay near 3-5×."""
ALLOC_CONST = 2 << 20
"""Fixed allowance (2 MiB) for interpreter objects, numpy temporaries and error formatting."""
TIME_LIMIT_S = 10.0
"""A case that runs longer is a hang (the readers take milliseconds on these inputs)."""

STATS: dict[str, collections.Counter] = collections.defaultdict(collections.Counter)
"""format -> outcome -> cases (printed by the conftest at the end of a run)."""
PEAKS: dict[str, tuple[int, int]] = collections.defaultdict(lambda: (0, 0))
"""format -> (largest peak allocation seen, input bytes of that case), for the report."""


def fuzz_settings(**kw) -> settings:
    """The active fuzz profile (``tests/fuzz/conftest.py``), optionally overridden."""
    return settings(settings.get_profile("relags-fuzz"), **kw)


class Hang(Exception):
    """Raised by the alarm inside a reader that runs past TIME_LIMIT_S."""


def _alarm(signum, frame):  # pragma: no cover - only on a hang
    raise Hang(f"reader ran past {TIME_LIMIT_S} s")


@contextlib.contextmanager
def _time_bound():
    old = signal.signal(signal.SIGALRM, _alarm)
    signal.setitimer(signal.ITIMER_REAL, TIME_LIMIT_S)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)


def check(fmt: str, read: Callable[[], Any], files: Sequence[Path], named: Sequence[Path] | None = None) -> Any:
    """Run ``read()`` under the contract; return its value or the InputError it raised.

    Args:
        fmt: format name (statistics key).
        read: the reader call.
        files: the input files the reader may read (their total size sets the allocation bound).
        named: the files an error may name (default ``files``): its message must contain one
            of their names.
    """
    files = [Path(f) for f in files]
    size = sum(f.stat().st_size for f in files if f.is_file())
    started = not tracemalloc.is_tracing()
    if started:
        tracemalloc.start()
    tracemalloc.reset_peak()
    base = tracemalloc.get_traced_memory()[0]
    t0 = time.perf_counter()
    try:
        with warnings.catch_warnings(), _time_bound():
            warnings.simplefilter("error")
            try:
                out = read()
            except InputError as e:
                out = e
    finally:
        peak = tracemalloc.get_traced_memory()[1] - base
        if started:
            tracemalloc.stop()
    dt = time.perf_counter() - t0
    if peak > PEAKS[fmt][0]:
        PEAKS[fmt] = (peak, size)
    bound = ALLOC_FACTOR * size + ALLOC_CONST
    assert peak <= bound, f"{fmt}: peak allocation {peak} B > bound {bound} B for {size} input bytes"
    assert dt < TIME_LIMIT_S, f"{fmt}: took {dt:.1f} s"
    if isinstance(out, InputError):
        msg = str(out)
        assert "\n" not in msg and "\r" not in msg, f"multi-line error message: {msg!r}"
        names = [Path(f).name for f in (named if named is not None else files)]
        assert out.path is not None and any(n in msg for n in names), f"error names none of {names}: {msg!r}"
        STATS[fmt][f"error:{type(out).__name__}"] += 1
    else:
        STATS[fmt]["loaded"] += 1
    return out


# ------------------------------------------------------------------------------ byte mutations

SPECIAL_F32 = [float("nan"), float("inf"), float("-inf"), 3.4e38, -3.4e38, 1e-45, 0.0, -0.0, 1e30, 89.0, 1000.0]
SPECIAL_U64 = [0, 1, 2**31 - 1, 2**31, 2**32 - 1, 2**32, 2**40, 2**62, 2**63 - 1, 2**63, 2**64 - 1]
SPECIAL_F64 = [float("nan"), float("inf"), float("-inf"), 1.7e308, -1.7e308, 5e-324, 0.0, -0.0, 1e300, 1e-300]


@st.composite
def special_bytes(draw) -> bytes:
    """4 or 8 bytes of an interesting float / integer bit pattern."""
    kind = draw(st.sampled_from(["f4", "f8", "u4", "u8", "i4", "raw"]))
    end = draw(st.sampled_from("<>"))
    if kind == "f4":
        return struct.pack(end + "f", draw(st.sampled_from(SPECIAL_F32)))
    if kind == "f8":
        return struct.pack(end + "d", draw(st.sampled_from(SPECIAL_F64)))
    if kind == "u8":
        return struct.pack(end + "Q", draw(st.sampled_from(SPECIAL_U64)))
    if kind == "u4":
        return struct.pack(end + "I", draw(st.sampled_from([v for v in SPECIAL_U64 if v < 2**32])))
    if kind == "i4":
        return struct.pack(end + "i", draw(st.sampled_from([-1, -(2**31), 2**31 - 1, 7, 12, 99])))
    return draw(st.binary(min_size=1, max_size=8))


@st.composite
def byte_mutation(draw, seed: bytes, lo: int = 0, hi: int | None = None, max_ops: int = 3) -> bytes:
    """``seed`` with 1..max_ops edits (flip, overwrite with a special pattern, insert, delete,
    duplicate a range, truncate) at positions in [lo, hi)."""
    data = bytearray(seed)
    for _ in range(draw(st.integers(1, max_ops))):
        n = len(data)
        top = min(hi if hi is not None else n, n)
        op = draw(st.sampled_from(["flip", "special", "insert", "delete", "dup", "truncate", "byte"]))
        if n == 0:
            data += draw(st.binary(min_size=1, max_size=16))
            continue
        pos = draw(st.integers(min(lo, max(n - 1, 0)), max(min(lo, n - 1), top - 1)))
        if op == "flip":
            data[pos] ^= 1 << draw(st.integers(0, 7))
        elif op == "byte":
            data[pos] = draw(st.sampled_from([0, 0x0A, 0x0D, 0x20, 0x7F, 0x80, 0xFF, ord("-"), ord("9"), ord("e")]))
        elif op == "special":
            b = draw(special_bytes())
            data[pos : pos + len(b)] = b
        elif op == "insert":
            data[pos:pos] = draw(st.binary(min_size=1, max_size=16))
        elif op == "delete":
            del data[pos : pos + draw(st.integers(1, 16))]
        elif op == "dup":
            k = draw(st.integers(1, 64))
            data[pos:pos] = data[pos : pos + k]
        else:
            del data[pos:]
    return bytes(data)


# ------------------------------------------------------------------------------ text mutations

WEIRD_TOKENS = ["nan", "NaN", "inf", "-inf", "1e39", "1e400", "-1e400", "1e308", "-0", "0", "-1", "", "x",
                "0x10", "1_0", "\u0661", "4294967296", "2147483648", "18446744073709551616",
                "9" * 30, "1.5", "1e-400", "+1", "--1", "1e", ".", "#", "\x00", "\xff"]  # fmt: skip


@st.composite
def token_mutation(draw, text: str, lo_line: int = 0, max_ops: int = 3) -> str:
    """``text`` with 1..max_ops token or line edits on lines ≥ lo_line (replace a token with a
    weird one, delete or duplicate a token or a line, swap two lines, append digits)."""
    lines = text.split("\n")
    for _ in range(draw(st.integers(1, max_ops))):
        if len(lines) <= lo_line:
            lines.append(draw(st.sampled_from(WEIRD_TOKENS)))
            continue
        i = draw(st.integers(lo_line, len(lines) - 1))
        toks = lines[i].split(" ")
        op = draw(st.sampled_from(["replace", "replace", "deltok", "duptok", "delline", "dupline", "swap", "digit"]))
        j = draw(st.integers(0, len(toks) - 1))
        if op == "replace":
            toks[j] = draw(st.sampled_from(WEIRD_TOKENS))
        elif op == "deltok":
            del toks[j]
        elif op == "duptok":
            toks.insert(j, toks[j])
        elif op == "digit":
            toks[j] = toks[j] + draw(st.sampled_from(["0", "1", "9", "e5", "99999999999"]))
        elif op == "delline":
            del lines[i]
            continue
        elif op == "dupline":
            lines.insert(i, lines[i])
            continue
        elif op == "swap":
            k = draw(st.integers(lo_line, len(lines) - 1))
            lines[i], lines[k] = lines[k], lines[i]
            continue
        lines[i] = " ".join(toks)
    return "\n".join(lines)


# ------------------------------------------------------------------------------- npy mutations

NPY_DESCRS = ["<f4", ">f4", "<f8", "<f2", "<i4", "<i8", "|u1", "|b1", "<c8", "<U4", "|S3", "|V4", "|O", "<M8[s]",
              "[('a', '<f4')]", "[('a', '|O')]", "('<f4', (1000000000,))", "'<f4'", "<f99", "object", "None",
              "{}"]  # fmt: skip
NPY_SHAPES = ["()", "(0,)", "(4, 0, 8)", "(1000000000,)", "(4, 100000, 100000)", "(10**12,)", "(2**62, 4)",
              "(-1, 6, 8)", "(4.0, 6, 8)", "('a',)", "[4, 6, 8]", "(4, 6, 8, 1)", "(" * 200 + ")" * 200]  # fmt: skip


def _npy(descr: str, shape: str, fortran: str, body: bytes, version: int) -> bytes:
    d = descr if descr[0] in "[('{N" else repr(descr)
    text = "{'descr': %s, 'fortran_order': %s, 'shape': %s, }" % (d, fortran, shape)
    pad = (64 - (10 + len(text) + 1) % 64) % 64 if version == 1 else (64 - (12 + len(text) + 1) % 64) % 64
    head = (text + " " * pad + "\n").encode("latin-1")
    size = len(head).to_bytes(2 if version == 1 else 4, "little")
    return b"\x93NUMPY" + bytes([version, 0]) + size + head + body


def _body(npy: bytes) -> bytes:
    hl = int.from_bytes(npy[8:10], "little")
    return npy[10 + hl :]


@st.composite
def npy_header_edit(draw, seed: bytes, shapes: list[str] = ()) -> bytes:
    """``seed`` (.npy) with its header rewritten: dtype, shape, order, version, data cut or padded."""
    body = _body(seed)
    cut = draw(st.sampled_from([None, 0, 1, len(body) // 2, len(body) - 1, len(body) + 8]))
    if cut is not None:
        body = body[:cut] if cut <= len(body) else body + bytes(cut - len(body))
    descr = draw(st.sampled_from(NPY_DESCRS))
    shape = draw(st.sampled_from(NPY_SHAPES + list(shapes)))
    order = draw(st.sampled_from(["False", "True", "1", "'x'"]))
    return _npy(descr, shape, order, body, draw(st.sampled_from([1, 2, 3, 9])))



# ------------------------------------------------------------------------------ JSON mutations

HUGE_INT = "\x01HUGE\x01"
"""Marker dump_json expands to a 5000-digit integer (past Python's 4300-digit str->int limit)."""


def json_leaf() -> st.SearchStrategy:
    return st.one_of(
        st.none(),
        st.booleans(),
        st.sampled_from([0, -1, 1, 2**31, 2**63, 2**64, 10**30, 10**400, HUGE_INT]),
        st.integers(-1000, 1000),
        st.sampled_from([0.5, -0.5, 1e308, -1e308, 5e-324, float("nan"), float("inf"), float("-inf"), 1e-300]),
        st.floats(allow_nan=True, allow_infinity=True),
        st.text(max_size=8),
        st.sampled_from(["", "1", "1.5", "nan", "\x00", "../../etc/passwd", "a" * 300]),
    )


def json_value() -> st.SearchStrategy:
    return st.recursive(json_leaf(), lambda c: st.lists(c, max_size=4) | st.dictionaries(st.text(max_size=6), c, max_size=4),
                        max_leaves=8)  # fmt: skip


def _paths(v: Any, prefix: tuple = ()) -> list[tuple]:
    out = [prefix]
    if isinstance(v, dict):
        for k, x in v.items():
            out += _paths(x, prefix + (k,))
    elif isinstance(v, list):
        for i, x in enumerate(v):
            out += _paths(x, prefix + (i,))
    return out


def _get(v: Any, path: tuple) -> Any:
    for k in path:
        v = v[k]
    return v


@st.composite
def json_mutation(draw, seed: Any, max_ops: int = 3) -> Any:
    """A deep copy of ``seed`` with 1..max_ops structural edits: replace a node by another JSON
    value (huge/NaN numbers, wrong types, nested garbage), delete a key or list item, duplicate a
    list item, wrap a node in deep nesting, or swap a node with one of its siblings' values."""
    v = json.loads(json.dumps(seed))
    for _ in range(draw(st.integers(1, max_ops))):
        paths = _paths(v)
        path = draw(st.sampled_from(paths))
        op = draw(st.sampled_from(["replace", "replace", "delete", "dup", "nest", "empty", "type"]))
        node = _get(v, path)
        if op == "replace":
            new = draw(json_value())
        elif op == "nest":  # a marker dump_json expands into deep nesting (json.dumps would recurse)
            new = f"\x01DEEP{draw(st.sampled_from([2, 50, 5000, 100000]))}\x01"
        elif op == "empty":
            new = {} if isinstance(node, dict) else [] if isinstance(node, list) else None
        elif op == "type":
            new = str(node) if not isinstance(node, str) else [node]
        elif op in ("delete", "dup") and path:
            parent = _get(v, path[:-1])
            if op == "delete":
                del parent[path[-1]]
            elif isinstance(parent, list):
                parent.insert(path[-1], json.loads(json.dumps(node)))
            continue
        else:
            continue
        if path:
            _get(v, path[:-1])[path[-1]] = new
        else:
            v = new
    return v


_DEEP = re.compile(r'"\\u0001DEEP(\d+)\\u0001"')
_HUGE = '"\\u0001HUGE\\u0001"'


def dump_json(v: Any) -> bytes:
    """JSON text of ``v`` (NaN/Infinity literals allowed, as Python's json writes them), the
    nesting markers of :func:`json_mutation` expanded to ``[[...[0]...]]``."""
    text = json.dumps(v, indent=1)
    text = text.replace(_HUGE, "9" * 5000)
    return _DEEP.sub(lambda m: "[" * int(m.group(1)) + "0" + "]" * int(m.group(1)), text).encode()


def is_finite_number(x: Any) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)
