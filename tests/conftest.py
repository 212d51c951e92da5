"""Test-session options: slow validation runs are deselected unless asked for.

``python -X faulthandler -m pytest -q`` (the README's and CI's command) runs the default
suite; ``python -m pytest -m slow`` or ``--run-slow`` runs the long validation tests too.
"""

from __future__ import annotations

import pytest


def pytest_addoption(parser: pytest.Parser) -> None:
    parser.addoption(
        "--run-slow", action="store_true", default=False, help="also run tests marked slow"
    )


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    # An explicit -m expression (e.g. -m slow) is the user's choice: leave it alone.
    if config.getoption("--run-slow") or config.getoption("-m"):
        return
    skip_slow = pytest.mark.skip(reason="slow validation test: run with -m slow or --run-slow")
    for item in items:
        if "slow" in item.keywords:
            item.add_marker(skip_slow)
