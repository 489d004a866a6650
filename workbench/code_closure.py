"""The import closure of a module: every project module its ``import`` statements reach.

Used to key caches by code (:mod:`workbench.campaign.case_cache`,
:mod:`workbench.fused_loop`): the hash of each module's source, for the modules reachable by
an AST scan of ``import`` / ``from ... import`` statements, transitively, limited to files
under given roots (the project, an external variant's directory). Imports inside functions
count too (the scan walks the whole tree); dynamic imports (``importlib``) do not.
"""

from __future__ import annotations

import ast
import functools
import hashlib
import importlib.util
from pathlib import Path

__all__ = ["PROJECT_ROOT", "closure_hash", "import_closure"]

#: The repository root (the directory holding ``workbench/``).
PROJECT_ROOT = Path(__file__).resolve().parents[1]


def _imports(tree: ast.AST, module: str, is_package: bool) -> set[str]:
    """Absolute module names imported by ``tree`` (``from x import y`` gives x and x.y)."""
    out: set[str] = set()
    package = module if is_package else module.rpartition(".")[0]
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                parts = package.split(".")
                base = ".".join(parts[: len(parts) - node.level + 1])
                name = f"{base}.{node.module}" if node.module else base
            else:
                name = node.module or ""
            if name:
                out.add(name)
                out.update(f"{name}.{a.name}" for a in node.names if a.name != "*")
    return out


@functools.lru_cache(maxsize=64)
def import_closure(modules: tuple[str, ...], roots: tuple[str, ...]) -> tuple[tuple[str, str], ...]:
    """``(module, sha256 of its source)`` for every module reachable from ``modules`` by
    ``import`` statements (AST scan, transitively, parent packages included) whose file lies
    under one of ``roots``; sorted by name. Modules elsewhere (the standard library,
    installed packages) are not followed."""
    root_paths = [Path(r).resolve() for r in roots]
    seen: dict[str, str] = {}
    stack = list(modules)
    while stack:
        name = stack.pop()
        if name in seen:
            continue
        seen[name] = ""
        try:
            spec = importlib.util.find_spec(name)
        except (ImportError, ValueError):
            spec = None
        origin = getattr(spec, "origin", None)
        if not origin or not origin.endswith(".py"):
            continue
        path = Path(origin).resolve()
        if not any(path.is_relative_to(r) for r in root_paths):
            continue
        src = path.read_bytes()
        seen[name] = hashlib.sha256(src).hexdigest()
        is_package = path.name == "__init__.py"
        parents = [name.rsplit(".", i)[0] for i in range(1, name.count(".") + 1)]
        stack.extend(parents)
        stack.extend(_imports(ast.parse(src), name, is_package))
    return tuple(sorted((k, v) for k, v in seen.items() if v))


def closure_hash(modules: tuple[str, ...], roots: tuple[str, ...] = (str(PROJECT_ROOT),)) -> str:
    """One sha256 hex digest over :func:`import_closure` of ``modules``."""
    h = hashlib.sha256()
    for name, digest in import_closure(tuple(modules), tuple(roots)):
        h.update(f"{name}={digest}\n".encode())
    return h.hexdigest()
