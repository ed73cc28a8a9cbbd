"""The README's quick start is two commands that do all the set-up, and CI runs exactly them."""

import importlib.util
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
spec = importlib.util.spec_from_file_location("readme_commands", ROOT / ".ci" / "readme_commands.py")
readme_commands = importlib.util.module_from_spec(spec)
spec.loader.exec_module(readme_commands)


def test_quickstart_is_two_commands_and_the_first_installs_the_test_dependencies():
    install_and_run, tests = readme_commands.quickstart_commands((ROOT / "README.md").read_text())
    # this machine's exact versions (the CPU build of torch among them) from the constraints file CI uses
    assert install_and_run.startswith('pip install -c constraints.txt -e ".[test]" ')
    # tests/test_robomimic.py reads through robomimic; the robosuite envs need robosuite (docs/environments.md)
    assert "pip install -c constraints.txt --no-deps robomimic==0.3.0 robosuite==1.5.2" in install_and_run
    assert install_and_run.endswith("mvbench evaluate --encoder vipila")
    assert tests == "python -m pytest -q"


def test_ci_runs_the_readme_commands_and_installs_nothing_else_with_pip():
    ci = (ROOT / ".ci" / "run").read_text()
    assert "readme_commands.py README.md" in ci
    code = [line for line in ci.splitlines() if not line.lstrip().startswith("#")]
    assert not any("pip install" in line for line in code), "CI must not install Python packages the README does not"


def test_constraints_pin_what_pyproject_only_ranges():
    """pyproject.toml has ranges (a user's torch is kept); constraints.txt pins this machine's exact set."""
    import re

    import tomllib

    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    extras = {k: v for k, v in project["optional-dependencies"].items() if k != "dev"}  # dev: tools, not the suite's
    deps = project["dependencies"] + [d for extra in extras.values() for d in extra]
    assert not [d for d in deps if "==" in d], "exact pins belong in constraints.txt"
    pins = dict(re.findall(r"^([A-Za-z0-9_.\-]+)==(\S+)$", (ROOT / "constraints.txt").read_text(), re.M))
    norm = {k.lower().replace("_", "-"): v for k, v in pins.items()}
    assert norm["torch"] == "2.13.0" and norm["robosuite"] == "1.5.2" and norm["robomimic"] == "0.3.0"
    names = {re.split(r"[\[<>=!~; ]", d, maxsplit=1)[0].lower().replace("_", "-") for d in deps}
    assert names - {"mvbench"} <= set(norm), sorted(names - {"mvbench"} - set(norm))


def test_the_readme_states_the_measured_default_lane():
    """The test count and time in the quick start are docs/evidence/test-lanes.json's (scripts/time_test_lanes.py)."""
    import json
    import re

    lane = json.loads((ROOT / "docs" / "evidence" / "test-lanes.json").read_text())["lanes"]["default"]
    said = re.search(r"the default lane: (\d+) tests, (\d+) s on this 2-core machine", (ROOT / "README.md").read_text())
    assert said, "README's test command states the default lane's tests and time"
    assert lane["returncode"] == 0 and f"{said.group(1)} passed" in lane["summary"]
    assert abs(int(said.group(2)) - lane["wall_s"]) < 1 and lane["wall_s"] <= 300


def test_the_pinned_row_the_docs_quote_is_the_evidence_files():
    """README and docs/evaluation.md: pinned, this host prints the row the 99f0785 machine printed; natively, another."""
    import csv
    import json

    ev = ROOT / "docs" / "evidence"
    order = ["front", "front@+10", "front@+20", "front@+30", "left"]
    pinned = {r["eval_view"]: float(r["success"]) for r in csv.DictReader(open(ev / "quickstart-pinned-32280ae.csv"))}
    other = json.loads((ev / "timing-quickstart-99f0785.json").read_text())["success"]
    native = json.loads((ev / "quickstart-native-329b4fd.json").read_text())
    assert pinned == other and native["success"] != pinned and native["cpu_capability"] == ["AVX512"]
    assert {r["cpu_capability"] for r in csv.DictReader(open(ev / "quickstart-pinned-32280ae.csv"))} == {"AVX2"}
    quoted = " / ".join(f"{pinned[v]:.2f}" for v in order)  # 0.70 / 0.40 / ...
    readme = " ".join((ROOT / "README.md").read_text().split())
    assert quoted in readme and quoted in " ".join((ROOT / "docs" / "evaluation.md").read_text().split())


def test_contributing_states_the_measured_lanes():
    """CONTRIBUTING.md's lane table is docs/evidence/test-lanes.json's, every lane green and the default one <= 300 s."""
    import json
    import re

    lanes = json.loads((ROOT / "docs" / "evidence" / "test-lanes.json").read_text())["lanes"]
    text = (ROOT / "CONTRIBUTING.md").read_text()
    for name in ("default", "integration", "slow"):
        row = re.search(rf"^\| {name} \|.*\| (\d+) tests, (\d+) s \|$", text, re.M)
        assert row, f"CONTRIBUTING.md has no measured row for the {name} lane"
        lane = lanes[name]
        assert lane["returncode"] == 0 and f"{row.group(1)} passed" in lane["summary"]
        assert abs(int(row.group(2)) - lane["wall_s"]) < 1
    assert lanes["default"]["wall_s"] <= 300
