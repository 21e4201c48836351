"""The module vocabulary has one home: :mod:`app.core.modules`.

A module's name written as a string anywhere else in the application (or in the
dashboard's scripts) is a copy that can drift from the catalogue; code says
``ModuleName.GO_TO_ROOM`` and the dashboard asks ``GET /api/modules``.  Docstrings may
show a definition as an example; data files and migrations keep their frozen copies.
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

from app.core.modules import CATALOGUE, ModuleName

ROOT = Path(__file__).resolve().parents[2]
HOME = ROOT / "app" / "core" / "modules.py"
NAMES = frozenset(name.value for name in ModuleName)


def docstrings(tree: ast.AST) -> set[int]:
    """The ids of the string constants that are docstrings (a module's, a class's, a
    function's, or the string after an assignment that documents it)."""
    found: set[int] = set()
    for node in ast.walk(tree):
        body = getattr(node, "body", None)
        if not isinstance(body, list):
            continue
        for statement in body:
            if (
                isinstance(statement, ast.Expr)
                and isinstance(statement.value, ast.Constant)
                and isinstance(statement.value.value, str)
            ):
                found.add(id(statement.value))
    return found


def literals_in(path: Path, root: Path = ROOT) -> list[str]:
    tree = ast.parse(path.read_text(), filename=str(path))
    skip = docstrings(tree)
    return [
        f"{path.relative_to(root)}:{node.lineno}: {node.value!r}"
        for node in ast.walk(tree)
        if isinstance(node, ast.Constant)
        and isinstance(node.value, str)
        and node.value in NAMES
        and id(node) not in skip
    ]


def test_module_names_are_literals_only_in_the_catalogue() -> None:
    found = [
        hit
        for path in sorted((ROOT / "app").rglob("*.py"))
        if path != HOME
        for hit in literals_in(path)
    ]
    assert found == [], "\n".join(found)


def test_the_dashboard_names_no_module() -> None:
    names = "|".join(sorted(NAMES))
    quoted = re.compile(rf"""["'`]({names})["'`]""")
    found = [
        f"{path.relative_to(ROOT)}:{number}: {line.strip()}"
        for path in sorted((ROOT / "web").rglob("*.js"))
        for number, line in enumerate(path.read_text().splitlines(), 1)
        if quoted.search(line)
    ]
    assert found == [], "\n".join(found)


def test_the_scan_sees_a_literal(tmp_path: Path) -> None:
    # the scan above is only as good as its eye: a comparison with a name is seen, a
    # docstring showing one is not
    probe = tmp_path / "probe.py"
    probe.write_text(
        '"""Shows {"module": "navigate"} in a docstring."""\n\n'
        'def f(m: str) -> bool:\n    """Is it "park"?"""\n    return m == "go_to_room"\n'
    )
    assert literals_in(probe, tmp_path) == ["probe.py:5: 'go_to_room'"]


def test_every_catalogue_name_is_scanned_for() -> None:
    assert set(CATALOGUE) == {ModuleName(n) for n in NAMES}
    assert len(NAMES) == 7
