"""The boundaries of docs/ARCHITECTURE.md hold, and the import-linter contracts bite.

Every check runs ``lint-imports`` (what ``make lint`` runs) on a copy of the tree with a
forbidden import written into it.  The cases for the pure packages are generated from
the package listing, so a module added to ``app/scheduler`` or ``app/behaviour`` is
covered without touching this file.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
LINT_IMPORTS = Path(sys.executable).with_name("lint-imports")
PURE_PACKAGES = ("app/scheduler", "app/behaviour")
INJECTED = ("sqlalchemy", "app.db.engine", "pymunk")


def lint_imports(tree: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [str(LINT_IMPORTS), "--config", str(tree / "pyproject.toml"), "--no-cache"],
        cwd=tree,
        env={"PYTHONPATH": str(tree), "PATH": "/usr/bin:/bin"},
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )


def copy_tree(destination: Path) -> Path:
    shutil.copytree(ROOT / "app", destination / "app", ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copy(ROOT / "pyproject.toml", destination / "pyproject.toml")
    return destination


def dotted(path: str) -> str:
    """``app/scheduler/service.py`` → ``app.scheduler.service`` (a package: its name)."""
    parts = Path(path).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


PURE_MODULES = sorted(
    str(p.relative_to(ROOT)) for package in PURE_PACKAGES for p in (ROOT / package).rglob("*.py")
)


@pytest.fixture(scope="module")
def copy_of_tree(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return copy_tree(tmp_path_factory.mktemp("tree"))


def test_the_tree_keeps_its_contracts(copy_of_tree: Path) -> None:
    result = lint_imports(copy_of_tree)
    assert result.returncode == 0, result.stdout + result.stderr
    assert "0 broken" in result.stdout


def test_the_pure_packages_are_listed() -> None:
    # the generated cases below are only as good as this listing
    assert "app/scheduler/service.py" in PURE_MODULES
    assert "app/behaviour/engine.py" in PURE_MODULES
    assert len(PURE_MODULES) >= 20


@pytest.fixture(scope="module")
def injected_everywhere(tmp_path_factory: pytest.TempPathFactory) -> dict[str, tuple[int, str]]:
    """For each forbidden import: lint's exit code and report on a tree where every module
    of the pure packages imports it (each module's import is reported on its own line)."""
    outcomes: dict[str, tuple[int, str]] = {}
    for forbidden in INJECTED:
        tree = copy_tree(tmp_path_factory.mktemp("injected"))
        for module in PURE_MODULES:
            target = tree / module
            target.write_text(target.read_text() + f"\nimport {forbidden}  # noqa\n")
        result = lint_imports(tree)
        outcomes[forbidden] = (result.returncode, result.stdout + result.stderr)
    return outcomes


@pytest.mark.parametrize("forbidden", INJECTED)
@pytest.mark.parametrize("module", PURE_MODULES)
def test_a_forbidden_import_in_any_pure_module_breaks_the_lint(
    injected_everywhere: dict[str, tuple[int, str]], module: str, forbidden: str
) -> None:
    returncode, report = injected_everywhere[forbidden]
    assert returncode != 0
    line = len((ROOT / module).read_text().splitlines()) + 2  # the appended import
    assert f"{dotted(module)} -> {forbidden} (l.{line})" in report, report


@pytest.mark.parametrize(
    ("module", "forbidden", "contract"),
    [
        ("app/scheduler/model.py", "fastapi", "Pure cores import no framework"),
        ("app/core/clock.py", "app.db.engine", "The application is layered"),
        ("app/db/tables.py", "app.bootstrap", "The application is layered"),
        ("app/robot/worker.py", "app.db.engine", "The application is layered"),
        ("app/experiments/suite.py", "app.api.deps", "Nothing but app.main imports app.api"),
    ],
)
def test_a_forbidden_import_breaks_the_named_contract(
    copy_of_tree: Path, module: str, forbidden: str, contract: str
) -> None:
    target = copy_of_tree / module
    original = target.read_text()
    try:
        target.write_text(original + f"\nimport {forbidden}  # noqa\n")
        result = lint_imports(copy_of_tree)
    finally:
        target.write_text(original)
    assert result.returncode != 0
    broken = result.stdout.split("Broken contracts", 1)[-1]
    assert contract in broken
    assert f"{dotted(module)} -> {forbidden}" in broken


def test_a_new_top_level_module_must_be_given_a_layer(copy_of_tree: Path) -> None:
    stray = copy_of_tree / "app" / "stray.py"
    stray.write_text('"""A module nobody placed."""\n')
    try:
        result = lint_imports(copy_of_tree)
    finally:
        stray.unlink()
    assert result.returncode != 0
    assert "app.stray" in result.stdout + result.stderr
