"""The package layout holds: import contracts (pyproject's import-linter ones), no private names across modules,
no oversized modules or functions. Pure source analysis: nothing here imports JAX or runs a task."""

from __future__ import annotations

import ast
import os
import shutil
import site
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("sgd_jax", "envs_mjx")
#: Where the private-name rule applies: the packages and the scripts that use them (tests may reach internals).
SCANNED = (*PACKAGES, "benchmarks", "experiments")
MAX_MODULE_LINES = 500
MAX_FUNCTION_LINES = 60  # the body, without its docstring

#: Third-party private names the project relies on, each pinned by pyproject's exact simulator versions. A new one
#: must be added here with its reason, so a reader sees every place an upgrade can break.
THIRD_PARTY_PRIVATE = {
    ("envs_mjx/base.py", "mujoco.mjx._src"): "MJX's collision driver: the contact summary counts its pair groups",
    ("envs_mjx/base.py", "collision_driver._geom_groups"): "the same: MJX has no public API for the pair groups",
    ("envs_mjx/base.py", "collision_driver._COLLISION_FUNC"): "the same: which collision function each group runs",
    ("envs_mjx/ball_maze.py", "brax_mjx_pipeline._reformat_contact"): "brax's own contact layout for brax State",
    ("envs_mjx/ant.py", "mujoco.mjx._src"): "the contact summary counts the pairs MJX's `max_geom_pairs` cull keeps",
    ("envs_mjx/ant.py", "collision_driver._geom_groups"): "the same: MJX has no public API for the pair groups",
    ("benchmarks/ant_maze_physics.py", "mujoco.mjx._src"): "the profile times MJX's pipeline pieces one by one",
    ("benchmarks/ant_maze_physics.py", "collision_driver._geom_groups"): "the profile: each pair group alone",
    ("benchmarks/ant_maze_physics.py", "collision_driver._COLLISION_FUNC"): "the profile: each group's function",
    ("benchmarks/ant_maze_physics.py", "collision_driver._numeric"): "the profile: the model's max_geom_pairs",
    ("benchmarks/ant_maze_physics.py", "collision_driver._GEOM_NO_BROADPHASE"): "the profile: pairs MJX never culls",
    ("benchmarks/train_throughput.py", "fns.chunk._cache_size"): "jax's compile-cache size: evidence of no recompile",
}


def _lint(cwd: Path, env: dict | None = None) -> subprocess.CompletedProcess:
    code = "import sys; from importlinter.cli import lint_imports; sys.exit(lint_imports(no_cache=True, no_logo=True))"
    args = [sys.executable, *(["-S"] if env else []), "-c", code]
    return subprocess.run(args, cwd=cwd, env=env, capture_output=True, text=True, timeout=300)


def test_import_contracts_hold():
    out = _lint(ROOT)
    assert out.returncode == 0, out.stdout + out.stderr
    assert "broken" not in out.stdout.lower().replace("0 broken", "")


def test_import_contracts_catch_a_violation(tmp_path):
    """A copy of the packages with envs_mjx importing sgd_jax and core importing train breaks both contracts."""
    for name in PACKAGES:
        shutil.copytree(ROOT / name, tmp_path / name, ignore=shutil.ignore_patterns("__pycache__", "params"))
    shutil.copy(ROOT / "pyproject.toml", tmp_path / "pyproject.toml")
    with open(tmp_path / "envs_mjx" / "spec.py", "a", encoding="utf-8") as f:
        f.write("\nimport sgd_jax.core  # noqa: E402,F401\n")
    with open(tmp_path / "sgd_jax" / "core" / "keys.py", "a", encoding="utf-8") as f:
        f.write("\nfrom sgd_jax import train  # noqa: E402,F401\n")
    # -S: no site hooks, so the editable install's finder cannot point sgd_jax back at the real tree.
    paths = [str(tmp_path), *site.getsitepackages()]
    out = _lint(tmp_path, env={**os.environ, "PYTHONPATH": os.pathsep.join(paths)})
    text = out.stdout + out.stderr
    assert out.returncode != 0, text
    assert "envs_mjx.spec -> sgd_jax.core" in text, text
    assert "sgd_jax.core.keys -> sgd_jax.train" in text, text


def _sources(roots=SCANNED):
    for root in roots:
        yield from sorted((ROOT / root).rglob("*.py"))


def _project_module(name: str | None) -> bool:
    return bool(name) and name.split(".")[0] in PACKAGES


def _private_uses(path: Path) -> list[str]:
    """`from project.mod import _x` and `alias._x` where `alias` names a project module (not self/cls)."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    rel = path.relative_to(ROOT) if path.is_relative_to(ROOT) else path.name
    modules: set[str] = set()  # local names bound to project modules
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and _project_module(node.module):
            for alias in node.names:
                if alias.name.startswith("_") and not alias.name.startswith("__"):
                    found.append(f"{rel}:{node.lineno} from {node.module} import {alias.name}")
                modules.add(alias.asname or alias.name)  # may be a module (from sgd_jax import train)
        elif isinstance(node, ast.Import):
            for alias in node.names:
                if _project_module(alias.name):
                    modules.add(alias.asname or alias.name.split(".")[0])
    for node in ast.walk(tree):
        if isinstance(node, ast.Attribute) and node.attr.startswith("_") and not node.attr.startswith("__"):
            base = node.value
            while isinstance(base, ast.Attribute):
                base = base.value
            if isinstance(base, ast.Name) and base.id in modules:
                found.append(f"{rel}:{node.lineno} {ast.unparse(node)}")
    return found


def test_no_private_names_across_project_modules():
    found = [use for path in _sources() for use in _private_uses(path)]
    assert not found, "private names used across modules (make them public or keep them local):\n" + "\n".join(found)


def _third_party_private(path: Path) -> set[tuple[str, str]]:
    """Private modules imported from other packages, and private attributes reached on anything but self/cls or a
    project module (`_private_uses` covers those)."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    rel = str(path.relative_to(ROOT))
    modules = {alias.asname or alias.name.split(".")[0] for node in ast.walk(tree) if isinstance(node, ast.Import)
               for alias in node.names if _project_module(alias.name)}  # fmt: skip
    found = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module and not _project_module(node.module):
            local = (path.parent / f"{node.module}.py").is_file()  # a script folder's own helper (benchmarks/_common)
            if not local and any(p.startswith("_") and not p.startswith("__") for p in node.module.split(".")):
                found.add((rel, node.module))
        elif isinstance(node, ast.Attribute) and node.attr.startswith("_") and not node.attr.startswith("__"):
            base = node.value
            while isinstance(base, ast.Attribute):
                base = base.value
            root = base.id if isinstance(base, ast.Name) else None
            if root not in ("self", "cls", *modules) and node.attr != "_replace":  # NamedTuple._replace is public
                found.add((rel, ast.unparse(node)))
    return found


def test_third_party_private_names_are_listed():
    found = set().union(*(_third_party_private(path) for path in _sources()))
    unlisted = sorted(f"{rel}: {text}" for rel, text in found - set(THIRD_PARTY_PRIVATE))
    assert not unlisted, "private names of other packages; list each in THIRD_PARTY_PRIVATE with its reason:\n" + (
        "\n".join(unlisted)
    )


def _function_lengths(path: Path):
    tree = ast.parse(path.read_text(encoding="utf-8"))
    for node in ast.walk(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            body = node.body
            first = body[0]
            has_doc = isinstance(first, ast.Expr) and isinstance(first.value, ast.Constant)
            start = body[1].lineno if has_doc and len(body) > 1 else first.lineno
            yield node.name, node.lineno, node.end_lineno - start + 1


def test_no_oversized_modules_or_functions():
    problems = []
    for path in _sources(PACKAGES):
        rel = path.relative_to(ROOT)
        lines = len(path.read_text(encoding="utf-8").splitlines())
        if lines > MAX_MODULE_LINES:
            problems.append(f"{rel}: {lines} lines (at most {MAX_MODULE_LINES})")
        for name, lineno, length in _function_lengths(path):
            if length > MAX_FUNCTION_LINES:
                problems.append(f"{rel}:{lineno} {name}: {length} lines (at most {MAX_FUNCTION_LINES})")
    assert not problems, "\n".join(problems)


@pytest.mark.parametrize(
    "source, expected",
    [
        ("from sgd_jax.core.keys import _hidden\n", 1),
        ("from sgd_jax import train\ntrain._secret(1)\n", 1),
        ("import envs_mjx.ant as a\na._find(0)\n", 1),
        ("from sgd_jax import train\ntrain.public(1)\nself._own = 1\n", 0),
    ],
)
def test_private_name_scan_finds_what_it_should(tmp_path, source, expected):
    path = tmp_path / "probe.py"
    path.write_text(textwrap.dedent(source), encoding="utf-8")
    assert len(_private_uses(path)) == expected
