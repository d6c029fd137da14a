"""No module of the repository edits ``sys.path``: tools, tests and packages import the
packages as installed (``pip install -e``), and the tools run as ``python tools/NAME.py``."""

from __future__ import annotations

import ast
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
EDITS = {"insert", "append", "extend", "remove", "pop", "clear", "__setitem__", "__iadd__"}


def _edits(tree: ast.AST) -> list[int]:
    """Lines that call a mutating method of ``sys.path`` or assign to it."""
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) \
                and node.func.attr in EDITS and ast.unparse(node.func.value) == "sys.path":
            out.append(node.lineno)
        elif isinstance(node, (ast.Assign, ast.AugAssign)):
            targets = node.targets if isinstance(node, ast.Assign) else [node.target]
            if any(ast.unparse(t).startswith("sys.path") for t in targets):
                out.append(node.lineno)
    return out


def test_no_python_file_of_the_repository_edits_sys_path():
    found = []
    tops = [d for d in REPO.iterdir() if not d.name.startswith(".") and d.name != "build"]
    paths = [t for t in tops if t.suffix == ".py"] + [f for t in tops if t.is_dir()
                                                     for f in t.rglob("*.py")]
    for path in sorted(paths):
        rel = path.relative_to(REPO)
        tree = ast.parse(path.read_text(encoding="utf-8"), str(path))
        found += [f"{rel}:{line}" for line in _edits(tree)]
    assert not found, "sys.path edited at " + ", ".join(found)
