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
