"""The default library has one source in the code, and the migration seeds the same."""

from __future__ import annotations

from app.core.default_library import DEFAULT_LIBRARY
from app.core.modules import CATALOGUE
from tests.unit.scheduler.support import default_library


def test_the_migration_seeds_what_the_code_defines() -> None:
    assert dict(DEFAULT_LIBRARY) == default_library()


def test_every_module_of_the_defaults_is_in_the_catalogue() -> None:
    used = {
        m["module"]
        for definition in DEFAULT_LIBRARY.values()
        for subtask in definition["subtasks"]
        for m in subtask["modules"]
    }
    assert used <= set(CATALOGUE)
