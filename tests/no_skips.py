"""A pytest plugin: in CI a skipped test fails, since CI installs every extra and a skip there means a broken
install (a missing package turned a test into a skip, and the suite went green without testing it).

On with ``CI=true`` (CI's environment) or ``MVBENCH_NO_SKIPS=1``; tests/conftest.py loads it.
"""

from __future__ import annotations

import os

import pytest


def no_skips() -> bool:
    return os.environ.get("CI", "").lower() == "true" or os.environ.get("MVBENCH_NO_SKIPS") == "1"


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    outcome = yield
    report = outcome.get_result()
    if report.skipped and not hasattr(report, "wasxfail") and no_skips():
        reason = report.longrepr[2] if isinstance(report.longrepr, tuple) else str(report.longrepr)
        report.outcome = "failed"
        report.longrepr = f"skipped in CI, where every extra is installed: {reason}"
