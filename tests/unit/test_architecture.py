"""The boundaries of STYLE.md hold, and the import-linter contracts really enforce them."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
LINT_IMPORTS = Path(sys.executable).with_name("lint-imports")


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


@pytest.fixture(scope="module")
def copy_of_tree(tmp_path_factory: pytest.TempPathFactory) -> Path:
    tree = tmp_path_factory.mktemp("tree")
    shutil.copytree(ROOT / "app", tree / "app", ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copy(ROOT / "pyproject.toml", tree / "pyproject.toml")
    return tree


def test_the_tree_keeps_its_contracts(copy_of_tree: Path) -> None:
    result = lint_imports(copy_of_tree)
    assert result.returncode == 0, result.stdout + result.stderr


@pytest.mark.parametrize(
    ("module", "forbidden"),
    [
        ("app/behaviour/__init__.py", "sqlalchemy"),
        ("app/behaviour/__init__.py", "pymunk"),
        ("app/scheduler/model.py", "fastapi"),
        ("app/core/clock.py", "app.db.engine"),
    ],
)
def test_a_forbidden_import_breaks_the_build(
    copy_of_tree: Path, module: str, forbidden: str
) -> None:
    target = copy_of_tree / module
    original = target.read_text()
    try:
        target.write_text(original + f"\nimport {forbidden}  # noqa\n")
        result = lint_imports(copy_of_tree)
    finally:
        target.write_text(original)
    assert result.returncode != 0
    assert "BROKEN" in result.stdout
    assert forbidden.split(".")[0] in result.stdout
