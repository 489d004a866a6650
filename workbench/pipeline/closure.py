"""Which source files a stage's result depends on: the import closure of its module.

A stage's code hash covers every module its function can run, found by reading source, never
by importing it (a cached run imports only the engine). Starting from the stage's module, an
AST scan collects, transitively:

- ``import a.b.c`` and ``from a.b import c`` anywhere in a module, inside functions and
  methods included (``from . import x`` and ``from ..y import z`` are resolved against the
  module's package). Importing ``a.b.c`` runs ``a/__init__.py`` and ``a/b/__init__.py``
  too, so those count;
- ``importlib.import_module("a.b")`` and ``__import__("a.b")`` with a literal name: an
  import that happens to be written as a call.

A string constant elsewhere in a module is data, not an import, and is not followed: the
variant registry's ``"module:function"`` builders in the catalogue, which every stage
imports for its names, would otherwise put every controller into every stage's code hash
(an edit to a controller re-ran acquire). Code bound late by a string is reached another
way: the stage that runs it imports its module (the trials stage imports the builders'
module, :mod:`workbench.campaign.variants`), or the string is a stage parameter (a
``"package.module:Factory"`` controller given with ``--set``), and parameter values are
followed by :meth:`.cache.KeyBuilder.code`.

Imports inside ``if TYPE_CHECKING:`` are left out: they never run.

Which modules are followed: the ``workbench`` package, the stage module's own top-level
package, and any other module found outside the standard library and the installed
third-party packages (the project's own code on ``sys.path``). Installed libraries (numpy,
pandas, ...) are not followed: their versions, not their sources, are what matter. The engine
itself (``workbench.pipeline``) is not followed either: it decides what runs, not what a stage
computes, and a change in how it writes artifacts bumps ``ENGINE_VERSION``.

Parsing is the slow part (about 2 ms a file), so the modules each source file references are
memoised on disk by the file's sha256 (:class:`ScanMemo`, ``<data_dir>/.code-scan.json``): a
cached run reads and hashes the files but parses none. The memo is keyed by content, so it
can never be stale; a damaged one is ignored and rewritten. Within one process every scan
shares one memo as well, so a file is parsed at most once per process.

Dynamic imports the scan cannot see (``importlib.import_module(name)`` with a computed
``name``) and data files read at run time are what the ``code = [...]`` and ``deps`` keys of
a pipeline declaration are for.
"""

from __future__ import annotations

import ast
import hashlib
import importlib.util
import json
import os
import re
import site
import sys
import sysconfig
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path

#: The engine package: never part of a stage's code closure (see the module docstring).
ENGINE_PACKAGE = __name__.rpartition(".")[0]
#: Always followed, even when installed into site-packages.
LIBRARY_PACKAGE = ENGINE_PACKAGE.partition(".")[0]

_IDENT = r"[A-Za-z_][A-Za-z0-9_]*"
#: ``"pkg.mod"`` (at least one dot) or ``"pkg.mod:attr"`` / ``"mod:attr"``.
_MODULE_REF = re.compile(rf"^({_IDENT}(?:\.{_IDENT})*)(?::{_IDENT}(?:\.{_IDENT})*)?$")


@dataclass(frozen=True)
class ModuleSource:
    """A module found on ``sys.path``: its dotted name, source file, and whether it is a package."""

    name: str
    path: Path
    is_package: bool

    @property
    def package(self) -> str:
        """The package that relative imports in this module are resolved against."""
        return self.name if self.is_package else self.name.rpartition(".")[0]


def module_ref_target(text: str, require_colon: bool = False) -> str | None:
    """The module named by ``"pkg.mod"`` or ``"pkg.mod:attr"``, else None.

    Parameters
    ----------
    text : str
        Any string.
    require_colon : bool
        Accept only the ``module:attribute`` form (used for parameter values, where a dotted
        word such as ``"rig.toml"`` is more likely a file name than a module).
    """
    m = _MODULE_REF.match(text)
    if m is None:
        return None
    if ":" not in text and (require_colon or "." not in text):
        return None
    return m.group(1)


def _installed_dirs() -> tuple[str, ...]:
    """Directories of the standard library and of installed distributions."""
    dirs = set()
    for key in ("stdlib", "platstdlib", "purelib", "platlib"):
        p = sysconfig.get_paths().get(key)
        if p:
            dirs.add(os.path.realpath(p))
    try:
        dirs.update(os.path.realpath(p) for p in site.getsitepackages())
    except AttributeError:  # pragma: no cover - virtualenv's old site.py
        pass
    user = site.getusersitepackages() if site.ENABLE_USER_SITE else None
    if user:
        dirs.add(os.path.realpath(user))
    return tuple(sorted(dirs))


def _under(path: str, dirs: Iterable[str]) -> bool:
    return any(path == d or path.startswith(d + os.sep) for d in dirs)


class ModuleFinder:
    """Find modules' source files on ``sys.path`` without importing anything.

    Only the top-level name is looked up with :func:`importlib.util.find_spec` (which does not
    import a top-level module); submodules are found by walking the package directories, so
    no package ``__init__`` runs. Results are memoised: make one finder per run.
    """

    def __init__(self) -> None:
        importlib.invalidate_caches()
        self._memo: dict[str, ModuleSource | None] = {}
        self._installed = _installed_dirs()
        self._followed_top: dict[str, bool] = {}

    def find(self, name: str) -> ModuleSource | None:
        """The module's source, or None when there is none (missing, built-in, compiled)."""
        if name in self._memo:
            return self._memo[name]
        found: ModuleSource | None = None
        parent, _, last = name.rpartition(".")
        if not parent:
            found = self._find_top(name)
        else:
            pkg = self.find(parent)
            if pkg is not None and pkg.is_package:
                found = _find_in(pkg.path.parent, name, last)
        self._memo[name] = found
        return found

    def _find_top(self, name: str) -> ModuleSource | None:
        mod = sys.modules.get(name)
        spec = getattr(mod, "__spec__", None) if mod is not None else None
        if spec is None:
            try:
                spec = importlib.util.find_spec(name)
            except (ImportError, ValueError):
                return None
        if spec is None:
            return None
        if spec.submodule_search_locations is not None:
            for loc in spec.submodule_search_locations:
                init = Path(loc) / "__init__.py"
                if init.is_file():
                    return ModuleSource(name, init, True)
            return None  # a namespace package: nothing of its own to hash
        origin = spec.origin
        if origin and origin.endswith(".py") and os.path.isfile(origin):
            return ModuleSource(name, Path(origin), False)
        return None

    def followed(self, name: str, stage_top: str) -> bool:
        """Whether ``name`` belongs to the code a stage is hashed over (module docstring)."""
        if name == ENGINE_PACKAGE or name.startswith(ENGINE_PACKAGE + "."):
            return False
        top = name.partition(".")[0]
        if top in (LIBRARY_PACKAGE, stage_top):
            return True
        if top not in self._followed_top:
            src = self.find(top)
            self._followed_top[top] = src is not None and not _under(
                os.path.realpath(src.path), self._installed
            )
        return self._followed_top[top]


def _find_in(directory: Path, name: str, last: str) -> ModuleSource | None:
    init = directory / last / "__init__.py"
    if init.is_file():
        return ModuleSource(name, init, True)
    mod = directory / f"{last}.py"
    if mod.is_file():
        return ModuleSource(name, mod, False)
    return None


def _is_type_checking(test: ast.expr) -> bool:
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"
    )


class _Refs(ast.NodeVisitor):
    """Collect candidate module names from one module's AST (see :func:`referenced_modules`)."""

    def __init__(self, package: str):
        self.package = package
        self.names: list[str] = []
        self.from_imports: list[tuple[str, list[str]]] = []

    def visit_If(self, node: ast.If) -> None:
        if _is_type_checking(node.test):
            for child in node.orelse:
                self.visit(child)
            return
        self.generic_visit(node)

    def visit_Import(self, node: ast.Import) -> None:
        self.names.extend(alias.name for alias in node.names)

    def visit_ImportFrom(self, node: ast.ImportFrom) -> None:
        base = node.module or ""
        if node.level:
            parts = self.package.split(".") if self.package else []
            if node.level - 1 > len(parts):
                return  # beyond the top-level package: Python refuses it too
            keep = parts[: len(parts) - (node.level - 1)]
            base = ".".join([*keep, *([base] if base else [])])
        if base:
            self.from_imports.append((base, [a.name for a in node.names if a.name != "*"]))

    def visit_Call(self, node: ast.Call) -> None:
        f = node.func
        name = f.id if isinstance(f, ast.Name) else f.attr if isinstance(f, ast.Attribute) else ""
        if name in _IMPORT_CALLS and node.args:
            arg = node.args[0]
            if isinstance(arg, ast.Constant) and isinstance(arg.value, str):
                if _MODULE_REF.match(arg.value) and ":" not in arg.value:
                    self.names.append(arg.value)
        self.generic_visit(node)


#: Calls whose literal first argument is a module imported at run time.
_IMPORT_CALLS = ("import_module", "__import__")


#: Lists of these hold statements; only statements can be ``import`` statements.
_STATEMENT_LISTS = (ast.stmt, ast.excepthandler, ast.match_case)


def _visit_statements(refs: _Refs, nodes: list) -> None:
    """What ``refs.visit`` collects from ``nodes`` when the source has no import call: the
    same names in the same order, visiting statements only (expressions, the bulk of a
    module, cannot hold an ``import`` statement)."""
    for node in nodes:
        if isinstance(node, ast.Import):
            refs.visit_Import(node)
        elif isinstance(node, ast.ImportFrom):
            refs.visit_ImportFrom(node)
        elif isinstance(node, ast.If) and _is_type_checking(node.test):
            _visit_statements(refs, node.orelse)
        else:
            for field in node._fields:
                value = getattr(node, field, None)
                if isinstance(value, list) and value and isinstance(value[0], _STATEMENT_LISTS):
                    _visit_statements(refs, value)


def referenced_modules(source: bytes, package: str, filename: str = "<source>") -> list[str]:
    """Module names a module's source may run: imports, ``from`` imports, literal
    ``import_module`` calls (module docstring).

    ``from a import b`` yields both ``a`` and ``a.b`` (``b`` may be a submodule; a name that
    is not a module is dropped when the closure resolves it). Parents are not added here.
    A source that names neither import call is scanned over its statements alone (the
    same result, several times faster than visiting every expression).

    Raises
    ------
    SyntaxError
        The source does not parse.
    """
    tree = ast.parse(source, filename=filename)
    refs = _Refs(package)
    if any(name.encode() in source for name in _IMPORT_CALLS):
        refs.visit(tree)
    else:
        _visit_statements(refs, tree.body)
    out = list(refs.names)
    for base, names in refs.from_imports:
        out.append(base)
        out.extend(f"{base}.{n}" for n in names)
    return out


#: Bump when :func:`referenced_modules` changes what it returns: the memo is then rebuilt.
SCAN_VERSION = 2  # 2: string constants are data, only import_module(literal) counts


#: Every scan this process made, by the same key as :class:`ScanMemo`'s: the stage keys, the
#: trials' per-case keys and the figure cache each scan overlapping closures, and a file is
#: parsed once per process whichever asks first (content-keyed, so never stale).
_PARSED: dict[str, list[str]] = {}


class ScanMemo:
    """On-disk memo ``sha256 of a source file -> referenced_modules(...)`` (module docstring).

    Parameters
    ----------
    path : Path, optional
        The JSON file; None keeps the memo in memory only.
    """

    def __init__(self, path: Path | None = None):
        self.path = path
        self._refs: dict[str, list[str]] = {}
        self._dirty = False
        if path is not None:
            try:
                data = json.loads(path.read_text())
                if data.get("version") == SCAN_VERSION and isinstance(data.get("refs"), dict):
                    self._refs = {
                        k: v
                        for k, v in data["refs"].items()
                        if isinstance(v, list) and all(isinstance(x, str) for x in v)
                    }
                    _PARSED.update(self._refs)
            except (OSError, ValueError, AttributeError):
                pass  # missing or damaged: start afresh

    def refs(self, src: ModuleSource, sha256: str) -> list[str]:
        """Modules ``src`` references, given the sha256 of its content (parsed only if this
        content was never seen). The key covers the package too, since relative imports
        resolve against it."""
        key = hashlib.sha256(f"{src.package}\0{sha256}".encode()).hexdigest()
        if key not in self._refs:
            if key not in _PARSED:
                data = src.path.read_bytes()
                try:
                    _PARSED[key] = referenced_modules(data, src.package, str(src.path))
                except SyntaxError as exc:
                    raise ValueError(
                        f"{src.name}: cannot parse {src.path.name} line {exc.lineno} ({exc.msg})"
                    ) from None
            self._refs[key] = _PARSED[key]
            self._dirty = True
        return self._refs[key]

    def save(self) -> None:
        """Write the memo if it grew (atomically; a failure to write is not an error)."""
        if self.path is None or not self._dirty:
            return
        tmp = self.path.with_name(f".{self.path.name}.tmp-{os.getpid()}")
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            tmp.write_text(json.dumps({"version": SCAN_VERSION, "refs": self._refs}))
            os.replace(tmp, self.path)
            self._dirty = False
        except OSError:
            tmp.unlink(missing_ok=True)


def _sha256_of(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _with_parents(name: str) -> list[str]:
    parts = name.split(".")
    return [".".join(parts[: i + 1]) for i in range(len(parts))]


class ImportClosure:
    """Import closures of stage modules, sharing one parse of each source file.

    Make one per run: files are read once, so edits made during the run are seen next run.
    """

    def __init__(
        self,
        finder: ModuleFinder | None = None,
        memo: ScanMemo | None = None,
        hash_file: Callable[[Path], str | None] | None = None,
    ) -> None:
        self.finder = finder or ModuleFinder()
        self.memo = memo or ScanMemo()
        self._hash = hash_file or _sha256_of
        self._edges: dict[str, list[str]] = {}

    def _edges_of(self, src: ModuleSource) -> list[str]:
        if src.name not in self._edges:
            sha = self._hash(src.path) or _sha256_of(src.path)
            self._edges[src.name] = self.memo.refs(src, sha)
        return self._edges[src.name]

    def modules(self, roots: Iterable[str], stage_top: str | None = None) -> dict[str, Path]:
        """Every followed module reachable from ``roots``: dotted name -> source file, sorted.

        Parameters
        ----------
        roots : iterable of str
            Module names to start from (the stage's module, declared ``code`` modules, modules
            named by ``module:attribute`` parameter values). Each must exist.
        stage_top : str, optional
            Top-level package followed besides ``workbench`` (default: the first root's).

        Raises
        ------
        ValueError
            ``<module>: cannot find module`` for a root that does not exist, or a source file
            that does not parse.
        """
        roots = list(roots)
        top = stage_top or (roots[0].partition(".")[0] if roots else LIBRARY_PACKAGE)
        found: dict[str, Path] = {}
        todo: list[str] = []
        for r in roots:
            if self.finder.find(r) is None:
                raise ValueError(f"{r}: cannot find module (no Python source on sys.path)")
            todo.extend(_with_parents(r))
        while todo:
            name = todo.pop()
            if name in found or not self.finder.followed(name, top):
                continue
            src = self.finder.find(name)
            if src is None:
                continue  # an attribute imported with ``from``, or a missing optional import
            found[name] = src.path
            for ref in self._edges_of(src):
                for n in _with_parents(ref):
                    if n not in found:
                        todo.append(n)
        return {n: found[n] for n in sorted(found)}
