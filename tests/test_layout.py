"""The package layout shows the data flow: stage subpackages import only from
earlier stages (and the shared private modules at the top), never forwards."""

import ast
from pathlib import Path

import bullseye

#: The stages in data-flow order; the shared ``bullseye._*`` modules come before all.
STAGES = ("sim", "snapshots", "tracers", "fields", "stats", "survey", "study", "inference", "cli")
PACKAGE = Path(bullseye.__file__).parent


def _imported_modules(path):
    """Absolute ``bullseye...`` names a module imports (relative imports resolved)."""
    module = ["bullseye", *path.relative_to(PACKAGE).with_suffix("").parts]
    package = module[:-1] if module[-1] != "__init__" else module[:-1]
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = package[: len(package) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            if target == "bullseye" or (node.level and not node.module):
                yield from (f"{target}.{alias.name}" for alias in node.names)
            else:
                yield target
        elif isinstance(node, ast.Import):
            yield from (alias.name for alias in node.names)


def _stage(name):
    parts = name.split(".")
    if parts[0] != "bullseye" or len(parts) < 2:
        return None
    return STAGES.index(parts[1]) if parts[1] in STAGES else -1


def test_stages_import_only_backwards():
    forward = []
    for path in sorted(PACKAGE.rglob("*.py")):
        own = _stage("bullseye." + ".".join(path.relative_to(PACKAGE).parts))
        if own is None or own < 0:
            continue  # the package root and the shared private modules
        for target in _imported_modules(path):
            stage = _stage(target)
            if stage is not None and stage > own:
                forward.append(f"{path.relative_to(PACKAGE)} imports {target}")
    assert not forward, "\n".join(forward)


def test_shared_private_modules_import_no_stage():
    for path in PACKAGE.glob("_*.py"):
        if path.name in ("__init__.py", "__main__.py"):
            continue  # the public face re-exports every stage
        stages = [
            t for t in _imported_modules(path) if (_stage(t) if _stage(t) is not None else -1) >= 0
        ]
        assert not stages, f"{path.name} imports {stages}"


def test_every_stage_is_a_package_of_the_flow():
    found = {p.name for p in PACKAGE.iterdir() if (p / "__init__.py").exists()}
    assert found == set(STAGES)


#: Longest module and function (numba kernels excepted) a reader should meet (issue 12).
MAX_MODULE_LINES = 700
MAX_FUNCTION_LINES = 80


def _is_numba_kernel(node):
    return any("numba" in ast.unparse(d) or "njit" in ast.unparse(d) for d in node.decorator_list)


def test_modules_and_functions_stay_short():
    long = []
    for path in sorted(PACKAGE.rglob("*.py")):
        text = path.read_text()
        if len(text.splitlines()) > MAX_MODULE_LINES:
            long.append(f"{path.relative_to(PACKAGE)}: {len(text.splitlines())} lines")
        for node in ast.walk(ast.parse(text)):
            if not isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                continue
            length = node.end_lineno - node.lineno + 1
            if length > MAX_FUNCTION_LINES and not _is_numba_kernel(node):
                long.append(f"{path.relative_to(PACKAGE)}: {node.name} is {length} lines")
    assert not long, "\n".join(long)


def test_test_modules_have_unique_basenames():
    # The rootdir import mode imports each test module by its basename: a second
    # tests/*/test_pipeline.py shadowed the first in a long-lived xdist worker, so the
    # subprocesses and pool workers that import it by name got the wrong module (workers
    # "died 3 times", a Dask run hung).
    names = [p.name for p in (PACKAGE.parents[1] / "tests").rglob("test_*.py")]
    assert sorted({n for n in names if names.count(n) > 1}) == []
