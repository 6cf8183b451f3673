"""numba's compiled-code cache, kept to the sources as they are.

numba checks a cached function against its own source file only. A kernel that calls a function
of another module (a pair formula of ``fluid.py``, a body of ``rigid_body.py`` that both
backends share) is compiled with that function inside it, so after an edit to the callee alone
it would load the old machine code from the cache and run it: the edited function in one
caller, the old one in another, with no error. :func:`drop_stale_caches` keeps a digest of each
source file of the package beside the cache and, for every file whose digest changed, removes
the cache files of its module and of every module that imports it, directly or through others,
function-local imports included, before anything is loaded from them; they are compiled again
on first use, and the rest of the cache stays.

``SURFVIEW_KEEP_NUMBA_CACHE=1`` turns this off, for a tool that sets a module's cache aside
itself (``studies/mutations.py``).
"""

from __future__ import annotations

import ast
import hashlib
import json
import os
from pathlib import Path

from .files import write_json_atomic

STAMP = "numba-sources.json"  # each source file's digest, as the cache beside it was compiled
CACHE_SUFFIXES = (".nbi", ".nbc")
KEEP_VARIABLE = "SURFVIEW_KEEP_NUMBA_CACHE"


def module_name(root: Path, path: Path) -> str:
    """``root/physics/kernel.py`` -> ``surfview.physics.kernel`` for the package at ``root``
    (a package: its ``__init__``'s name)."""
    parts = [root.name, *path.relative_to(root).with_suffix("").parts]
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def package_modules(root: Path) -> dict[str, Path]:
    """Every module of the package at ``root`` by name, with its file."""
    return {module_name(root, p): p for p in sorted(root.rglob("*.py"))}


def package_imports(root: Path) -> dict[str, set[str]]:
    """Each module of the package and the package's modules it imports anywhere in its file
    (relative imports resolved; ``from . import x`` names the module x)."""
    modules = package_modules(root)
    graph: dict[str, set[str]] = {}
    for name, path in modules.items():
        package = name if path.name == "__init__.py" else name.rpartition(".")[0]
        found: set[str] = set()
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Import):
                found.update(alias.name for alias in node.names)
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    anchor = package.split(".")[:len(package.split(".")) - node.level + 1]
                    base = ".".join([*anchor, *([base] if base else [])])
                found.add(base)
                found.update(f"{base}.{alias.name}" for alias in node.names)
        graph[name] = {m for m in found if m in modules and m != name}
    return graph


def with_importers(names: set[str], graph: dict[str, set[str]]) -> set[str]:
    """The modules ``names`` and every module that imports one of them, directly or through
    others: the modules whose compiled code may hold theirs."""
    found, todo = set(names), list(names)
    while todo:
        done = todo.pop()
        for name, imports in graph.items():
            if done in imports and name not in found:
                found.add(name)
                todo.append(name)
    return found


def cache_folders(source_file: Path) -> list[Path]:
    """Every folder numba may keep a source file's cache in, as numba's own locators say:
    under ``NUMBA_CACHE_DIR`` when set, beside the file (``__pycache__``), and the user-wide
    cache it falls back to when that is not writable."""
    from numba.core import caching, config

    def placeholder():  # (a locator takes a function only for its line number)
        pass

    locators = [caching.InTreeCacheLocator, caching.UserWideCacheLocator]
    if config.CACHE_DIR:
        locators.insert(0, caching.UserProvidedCacheLocator)
    return [Path(locator(placeholder, str(source_file)).get_cache_path()) for locator in locators]


def cache_files(source_file: Path, kind: int | None = None) -> list[Path]:
    """numba's cache files (indices and data) of the functions of one source file: in every
    folder numba may keep them in, or in the ``kind``-th of :func:`cache_folders` alone."""
    stem = source_file.stem + "."
    folders = cache_folders(source_file)
    if kind is not None:
        folders = folders[kind:kind + 1]
    return [path for folder in folders if folder.is_dir()
            for path in folder.iterdir()
            if path.name.startswith(stem) and path.suffix in CACHE_SUFFIXES]


def source_digests(root: Path) -> dict[str, str]:
    """SHA-256 of every ``*.py`` file below ``root``, by its path relative to root."""
    return {path.relative_to(root).as_posix(): hashlib.sha256(path.read_bytes()).hexdigest()
            for path in sorted(root.rglob("*.py"))}


def cache_kind(root: Path) -> int:
    """Which of :func:`cache_folders` numba keeps the package's cache in now: the first that
    can be written, as numba chooses its own (``NUMBA_CACHE_DIR`` when it is set; else beside
    the sources, or the user-wide cache when they are read-only); the first when none can."""
    folders = cache_folders(root / "__init__.py")
    for k, folder in enumerate(folders):
        try:
            folder.mkdir(parents=True, exist_ok=True)
        except OSError:
            continue
        if os.access(folder, os.W_OK | os.X_OK):
            return k
    return 0


def drop_stale_caches(root: Path) -> list[str]:
    """Remove the numba cache files of every module of the package at ``root`` that may hold
    code of a source file changed since the digests were last written (all of them when there
    are none), in the cache numba uses now (:func:`cache_kind`), then write the digests there;
    the names of the modules whose cache went. A folder it cannot write is left as it is
    (numba then compiles without a cache there)."""
    if os.environ.get(KEEP_VARIABLE, "") not in ("", "0"):
        return []
    root = Path(root)
    digests = source_digests(root)
    # The digests speak for the cache beside them alone: a run with a fresh NUMBA_CACHE_DIR
    # finds none there and must not take the cache beside the sources for stale
    kind = cache_kind(root)
    stamp = cache_folders(root / "__init__.py")[kind] / STAMP
    try:
        kept = json.loads(stamp.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        kept = None  # no digests yet: the cache files there are of unknown sources
    if kept == digests:
        return []
    modules = package_modules(root)
    if isinstance(kept, dict):
        changed = {module_name(root, root / rel) for rel in set(digests) | set(kept)
                   if digests.get(rel) != kept.get(rel)}
        stale = with_importers(changed & set(modules), package_imports(root))
    else:
        stale = set(modules)
    for name in sorted(stale):
        for path in cache_files(modules[name], kind):
            try:
                path.unlink()
            except OSError:
                pass  # another process removed it first, or the folder is read-only
    try:
        write_json_atomic(stamp, digests)
    except OSError:
        pass
    return sorted(stale)
