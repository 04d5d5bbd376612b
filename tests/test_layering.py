"""The library never imports the orchestration stack (ARCHITECTURE.md: imports point down only)."""

import ast
from pathlib import Path

FORBIDDEN = {"prefect", "prefect_dask", "dask", "distributed", "flows"}
LIB = Path(__file__).resolve().parents[1] / "relags"


def _imports(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(), filename=str(path))
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module.split(".")[0])
    return names


def test_library_imports_neither_prefect_nor_dask():
    offenders = {str(p.relative_to(LIB)): sorted(_imports(p) & FORBIDDEN) for p in LIB.rglob("*.py")}
    offenders = {k: v for k, v in offenders.items() if v}
    assert offenders == {}


def test_importing_relags_does_not_pull_in_prefect_or_dask():
    import subprocess
    import sys

    code = (
        "import sys, relags, relags.scene, relags.config, relags.errors\n"
        "bad = [m for m in ('prefect', 'dask', 'distributed') if m in sys.modules]\n"
        "sys.exit(1 if bad else 0)"
    )
    assert subprocess.run([sys.executable, "-c", code]).returncode == 0


# --------------------------------------------------------------------------- the import graph (issue 20)

ROOT = LIB.parent
PACKAGES = ("relags", "flows")


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _targets(node: ast.AST, here: str, is_pkg: bool, known: set[str]) -> set[str]:
    """The modules of ``known`` that one import statement names (``from a import b``: ``a.b`` when
    that is a module, else ``a``); function-level (lazy) imports count too."""
    if isinstance(node, ast.Import):
        return {a.name for a in node.names if a.name in known}
    if not isinstance(node, ast.ImportFrom):
        return set()
    base = node.module or ""
    if node.level:  # relative: from the package holding ``here``
        pkg = here.split(".") if is_pkg else here.split(".")[:-1]
        pkg = pkg[: len(pkg) - (node.level - 1)]
        base = ".".join(pkg + ([base] if base else []))
    subs = {f"{base}.{a.name}" for a in node.names} & known
    return subs if subs else ({base} & known)


def import_graph() -> dict[str, set[str]]:
    """Module -> the modules of relags/ and flows/ it imports (anywhere in the file)."""
    files = {_module_name(p): p for pkg in PACKAGES for p in (ROOT / pkg).rglob("*.py")}
    known = set(files)
    graph = {}
    for mod, p in files.items():
        tree = ast.parse(p.read_text(), filename=str(p))
        is_pkg = p.name == "__init__.py"
        graph[mod] = {t for node in ast.walk(tree) for t in _targets(node, mod, is_pkg, known)} - {mod}
    return graph


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components with more than one module (Tarjan), each sorted."""
    index, low, stack, on, out = {}, {}, [], set(), []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in sorted(graph.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return sorted(out)


def _is_package_init_edge(a: str, b: str) -> bool:
    """``relags.x`` importing ``relags.x.y`` and back through the package: Python's own package
    mechanics (the package's __init__ gathers its modules), not a cycle between two jobs."""
    return b.startswith(a + ".") or a.startswith(b + ".")


def test_no_import_cycle_within_relags_and_flows():
    graph = import_graph()
    pruned = {a: {b for b in bs if not _is_package_init_edge(a, b)} for a, bs in graph.items()}
    assert cycles(pruned) == []


def test_the_library_imports_nothing_from_flows():
    graph = import_graph()
    up = {a: sorted(b for b in bs if b.split(".")[0] == "flows") for a, bs in graph.items() if a.split(".")[0] == "relags"}
    assert {a: bs for a, bs in up.items() if bs} == {}


def test_the_cycle_finder_finds_a_planted_cycle_and_resolves_relative_imports(tmp_path):
    assert cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    tree = ast.parse("from . import build\nfrom ..render import raster\nfrom .llm import x\n")
    known = {"relags.graph.build", "relags.render.raster", "relags.graph.llm"}
    got = set().union(*(_targets(n, "relags.graph.geometry", False, known) for n in ast.walk(tree)))
    assert got == known


# --------------------------------------------------------------------------- benchmarks (issue 20)

BENCHMARKS = ROOT / "benchmarks"
TEST_MODULES = {p.stem for p in (ROOT / "tests").rglob("*.py")} | {"tests", "reference", "conftest"}
"""Module names only a ``sys.path`` into tests/ resolves (the shared pieces: :mod:`relags.references`)."""


def benchmark_reaches_into_tests(source: str) -> list[str]:
    """What in one benchmark's source imports a test module or points ``sys.path`` at tests/."""
    bad = []
    for node in ast.walk(ast.parse(source)):
        names = []
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names = [node.module]
        bad += [f"import {n}" for n in names if n.split(".")[0] in TEST_MODULES]
        if isinstance(node, ast.Call) and "sys.path" in ast.unparse(node.func) and "tests" in ast.unparse(node):
            bad.append(ast.unparse(node))
        if isinstance(node, ast.Assign) and any("sys.path" in ast.unparse(t) for t in node.targets) \
                and "tests" in ast.unparse(node.value):  # fmt: skip
            bad.append(ast.unparse(node))
    return bad


def test_no_benchmark_imports_a_test_module_or_puts_tests_on_the_path():
    found = {p.name: benchmark_reaches_into_tests(p.read_text()) for p in sorted(BENCHMARKS.glob("*.py"))}
    assert {k: v for k, v in found.items() if v} == {}


def test_the_benchmark_check_sees_the_old_ways_into_tests():
    old = (
        'import sys\nsys.path.insert(0, str(ROOT / "tests"))\nfrom test_degenerate import planted\n'
        'sys.path[:0] = [str(ROOT), str(ROOT / "tests" / "preprocess")]\nfrom reference.mask_nms import mask_nms_loop\n'
    )
    assert len(benchmark_reaches_into_tests(old)) == 4
    assert benchmark_reaches_into_tests("from relags.references.scenes import unit\nimport numpy\n") == []


# --------------------------------------------------------------------------- private names (issue 20)

SCANNED = ("relags", "flows", "benchmarks", "tests")
OWNED = ("relags", "flows")

PRIVATE_USES: dict[str, set[str]] = {}
"""Underscored names still used from outside their package, with the reason (none now). The test
fails on any new use and when a listed one is gone (drop it)."""


def _is_private(part: str) -> bool:
    return part.startswith("_") and not (part.startswith("__") and part.endswith("__"))


def _kind(dotted: str) -> str | None:
    p = ROOT.joinpath(*dotted.split("."))
    return "pkg" if (p / "__init__.py").is_file() else "mod" if p.with_suffix(".py").is_file() else None


def private_owner(dotted: str) -> str | None:
    """The package that owns the first underscored part of ``relags.a._b.c`` (None when all public)."""
    parts = dotted.split(".")
    if parts[0] not in OWNED:
        return None
    for i, part in enumerate(parts[1:], 1):
        if _is_private(part):
            owner = ".".join(parts[:i])
            return owner.rsplit(".", 1)[0] if _kind(owner) == "mod" else owner
    return None


def _imported_names(tree: ast.AST, here: str) -> list[str]:
    """Dotted names one module imports (``from a import b``: ``a.b``) and the ``mod._x`` attributes
    it reads from modules it imported."""
    modules, out = {}, []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [a.name for a in node.names]
            modules.update({a.asname: a.name for a in node.names if a.asname})
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                pkg = here.split(".")[: len(here.split(".")) - (node.level - 1)]
                base = ".".join(pkg + ([base] if base else []))
            for a in node.names:
                out.append(f"{base}.{a.name}")
                if _kind(f"{base}.{a.name}"):
                    modules[a.asname or a.name] = f"{base}.{a.name}"
    for node in ast.walk(tree):
        if isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) and node.value.id in modules:
            if _is_private(node.attr):
                out.append(f"{modules[node.value.id]}.{node.attr}")
    return out


def private_uses(path: Path, source: str) -> set[str]:
    """Underscored names of relags/flows that ``path`` (a file of the repository) uses from outside
    the package owning them (a subpackage of the owner counts as inside)."""
    here = ".".join(path.relative_to(ROOT).parent.parts)
    bad = set()
    for name in _imported_names(ast.parse(source), here):
        own = private_owner(name)
        if own is not None and here != own and not here.startswith(own + "."):
            bad.add(name)
    return bad


def test_no_module_uses_an_underscored_name_of_another_package():
    found = {}
    for top in SCANNED:
        for p in sorted((ROOT / top).rglob("*.py")):
            uses = private_uses(p, p.read_text())
            if uses:
                found[p.relative_to(ROOT).as_posix()] = uses
    new = {k: sorted(v - PRIVATE_USES.get(k, set())) for k, v in found.items() if v - PRIVATE_USES.get(k, set())}
    assert new == {}, "make these public (rename, update the callers) or stop using them from outside"
    gone = {k: sorted(v - found.get(k, set())) for k, v in PRIVATE_USES.items() if v - found.get(k, set())}
    assert gone == {}, "no longer used from outside: drop them from PRIVATE_USES"


def test_the_private_name_check_sees_imports_modules_and_attributes():
    src = (
        "from relags.hierarchy.build import knn_inputs, _secret\nfrom relags.hierarchy import merge_kernels, _x\n"
        "import relags.render._cpu\nfrom relags import manifest as M\nM._input_hash\n"
        "from numpy import _core\nfrom relags.render.result import RasterResult\n"
    )
    got = private_uses(ROOT / "benchmarks" / "x.py", src)
    want = {"relags.hierarchy.build._secret", "relags.hierarchy._x", "relags.render._cpu", "relags.manifest._input_hash"}
    assert got == want
    assert private_uses(ROOT / "relags" / "hierarchy" / "merge.py", "from relags.hierarchy.build import _secret\n") == set()
    assert private_uses(ROOT / "relags" / "eval" / "x.py", "from relags.encoder_fit import resolve_auto\n") == set()
