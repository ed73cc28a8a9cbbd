"""The no-skips plugin: with CI=true a skipped test (an ``importorskip`` of a missing package) fails."""

from __future__ import annotations

from pathlib import Path

import pytest

pytest_plugins = ["pytester"]

PLUGIN = Path(__file__).with_name("no_skips.py")


@pytest.mark.parametrize("ci, outcome", [("true", {"failed": 1, "passed": 1}), ("", {"skipped": 1, "passed": 1})])
def test_a_skip_fails_in_ci(pytester, monkeypatch, ci, outcome):
    pytester.makepyfile(no_skips=PLUGIN.read_text())
    pytester.makepyfile(test_it="""
import pytest

def test_missing():
    pytest.importorskip("a_package_nobody_installed")

def test_fine():
    pass
""")
    monkeypatch.setenv("CI", ci)
    monkeypatch.delenv("MVBENCH_NO_SKIPS", raising=False)
    result = pytester.runpytest_subprocess("-p", "no_skips", "-p", "no:cacheprovider")
    result.assert_outcomes(**outcome)
    if ci:
        result.stdout.fnmatch_lines(["*skipped in CI, where every extra is installed*a_package_nobody_installed*"])
