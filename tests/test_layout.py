"""One room per job (issue 20): modules of at most 400 lines, functions of at most 60, counted with ast.

The numba kernels are exempt: ``relags/render/cpu_kernels.py`` as a module (its kernels' signatures are
numba's price) and every function compiled by numba (``@njit``, ``@numba.jit``, ...). The few files
and functions still over the limits are listed below, each with its reason; the test fails when
one of them is back within the limits (drop it from the list) and on any new one.
"""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("relags", "flows")
MAX_MODULE, MAX_FUNCTION = 400, 60
KERNEL_MODULES = {"relags/render/cpu_kernels.py"}
KERNEL_DECORATORS = {"njit", "jit", "vectorize", "guvectorize", "stencil", "cfunc"}

LONG_MODULES: dict[str, str] = {}
"""Modules over 400 lines that issue 20 has not split yet, with the reason."""

LONG_FUNCTIONS: dict[str, str] = {}
"""Functions over 60 lines that issue 20 has not split yet, with the reason."""


def _modules():
    for pkg in PACKAGES:
        for p in sorted((ROOT / pkg).rglob("*.py")):
            yield p.relative_to(ROOT).as_posix(), p.read_text()


def _is_kernel(fn: ast.AST) -> bool:
    for d in fn.decorator_list:
        n = d.func if isinstance(d, ast.Call) else d
        if (n.attr if isinstance(n, ast.Attribute) else getattr(n, "id", "")) in KERNEL_DECORATORS:
            return True
    return False


def module_lines() -> dict[str, int]:
    """Module path -> line count, for every module of relags/ and flows/."""
    return {rel: len(text.splitlines()) for rel, text in _modules()}


def function_lines() -> dict[str, int]:
    """``path::name`` -> lines from ``def`` to its last line, for every function that is not a kernel."""
    out = {}
    for rel, text in _modules():
        for node in ast.walk(ast.parse(text, filename=rel)):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)) and not _is_kernel(node):
                key = f"{rel}::{node.name}"
                out[key] = max(out.get(key, 0), node.end_lineno - node.lineno + 1)
    return out


def test_no_module_is_over_400_lines_except_the_numba_kernels():
    long = {m: n for m, n in module_lines().items() if n > MAX_MODULE and m not in KERNEL_MODULES}
    assert sorted(set(long) - set(LONG_MODULES)) == [], long
    assert sorted(set(LONG_MODULES) - set(long)) == [], "within the limit now: drop it from LONG_MODULES"


def test_no_function_is_over_60_lines_outside_the_kernels():
    long = {f: n for f, n in function_lines().items() if n > MAX_FUNCTION and f.split("::")[0] not in KERNEL_MODULES}
    assert sorted(set(long) - set(LONG_FUNCTIONS)) == [], long
    assert sorted(set(LONG_FUNCTIONS) - set(long)) == [], "within the limit now: drop it from LONG_FUNCTIONS"


def test_the_size_counter_sees_a_long_function_and_skips_a_kernel(tmp_path):
    body = "\n".join(f"    x{i} = {i}" for i in range(70))
    src = f"import numba\n\ndef long():\n{body}\n\n@numba.njit(cache=True)\ndef kern():\n{body}\n"
    tree = ast.parse(src)
    fns = {n.name: (n.end_lineno - n.lineno + 1, _is_kernel(n)) for n in ast.walk(tree) if isinstance(n, ast.FunctionDef)}
    assert fns == {"long": (71, False), "kern": (71, True)}
