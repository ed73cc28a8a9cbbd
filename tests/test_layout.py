"""The package layout is the architecture: every import in mvbench points down the layers (README's Layout).

A module may import from its own layer and the layers before it in :data:`ORDER`, never from one after
it. A new module lands in a layer by its folder; a new top-level module of ``mvbench/`` must be one of
the bottom helpers, the CLI, or a public name that re-exports one layer (:data:`FACADES`).
"""

import ast
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
ORDER = ["bottom", "sim", "envs", "data", "encoders", "train", "evaluation", "reports", "diagnostics", "cli"]
BOTTOM = {"errors", "checks", "timing", "storage", "versions", "host", "cli_args"}
FOLDERS = {"sim", "data", "train", "evaluation", "reports", "diagnostics", "envs", "encoders"}
#: top-level modules that only re-export a layer under a short public name (``mvbench.wrappers``)
FACADES = {"wrappers": "evaluation"}


def layer(module: str) -> str | None:
    parts = module.split(".")
    if parts[0] != "mvbench" or len(parts) < 2:
        return None
    head = parts[1]
    if head in BOTTOM:
        return "bottom"
    if head in FACADES:
        return FACADES[head]
    return "cli" if head == "cli" else head if head in FOLDERS else None


def module_of(path: Path, root: Path = REPO) -> str:
    rel = path.relative_to(root).with_suffix("").as_posix()
    for folder in ("envs", "encoders"):
        if rel.startswith(folder + "/"):
            return f"mvbench.{folder}." + rel[len(folder) + 1 :].replace("/", ".")
    return rel.replace("/", ".")


def upward_imports(path: Path, root: Path = REPO) -> list[str]:
    me = layer(module_of(path, root))
    out = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names = [node.module] + ([f"mvbench.{a.name}" for a in node.names] if node.module == "mvbench" else [])
        elif isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        else:
            continue
        for name in names:
            there = layer(name)
            if me and there and ORDER.index(there) > ORDER.index(me):
                out.append(f"{path.relative_to(root)}:{node.lineno} ({me}) imports {name} ({there})")
    return out


def _sources() -> list[Path]:
    return [p for folder in ("mvbench", "envs", "encoders") for p in sorted((REPO / folder).rglob("*.py"))
            if p.name != "__init__.py" or p.parent.name != "mvbench"]  # fmt: skip


def test_every_import_points_down_the_layers():
    hits = [h for p in _sources() for h in upward_imports(p)]
    assert not hits, "\n".join(hits)


def test_every_module_is_in_a_layer():
    loose = [p.name for p in (REPO / "mvbench").glob("*.py") if p.stem not in BOTTOM | set(FACADES) | {"cli", "__init__"}]
    assert not loose, f"top-level modules outside the bottom helpers, the facades and the CLI: {loose}"
    for name in FACADES:  # a facade only re-exports: no code of its own
        tree = ast.parse((REPO / "mvbench" / f"{name}.py").read_text())
        assert all(isinstance(n, (ast.Expr, ast.ImportFrom, ast.Assign)) for n in tree.body), name
    assert all(layer(module_of(p)) for p in _sources()), "a module outside every layer"


def test_the_check_sees_an_upward_import(tmp_path):
    fake = tmp_path / "mvbench" / "sim" / "probe.py"
    fake.parent.mkdir(parents=True)
    fake.write_text("from mvbench.evaluation.results import read_rows\nfrom mvbench.errors import MvbenchError\n")
    assert upward_imports(fake, tmp_path) == [
        "mvbench/sim/probe.py:1 (sim) imports mvbench.evaluation.results (evaluation)"
    ]


#: What docs/ may hold: pages at its root, pictures and videos in img/, measured data in evidence/.
DOCS_DIRS = {"img", "evidence"}
PICTURES = {".png", ".gif", ".jpg", ".jpeg", ".svg", ".webp", ".mp4", ".webm"}


def misplaced_docs(docs: Path) -> list[str]:
    """Files of ``docs`` outside its layout: a root file that is not a page (.md), a root folder other than
    img/ and evidence/, or a file in img/ that is not a picture or video (data goes in evidence/)."""
    bad = []
    for p in sorted(docs.iterdir()):
        if p.is_dir() and p.name not in DOCS_DIRS or p.is_file() and p.suffix != ".md":
            bad.append(p.name)
    img = docs / "img"
    if img.is_dir():
        bad += [f"img/{p.relative_to(img)}" for p in sorted(img.rglob("*")) if p.is_file() and p.suffix.lower() not in PICTURES]
    return bad


def test_docs_root_holds_pages_and_pictures_only():
    bad = misplaced_docs(REPO / "docs")
    assert not bad, f"docs/ holds pages (*.md), img/ (pictures) and evidence/ (data); move these to docs/evidence/: {bad}"


def test_the_docs_check_sees_data_at_the_root(tmp_path):
    for name in ("page.md", "img/view.png", "evidence/bench.json", "bench.json", "img/table.csv", "notes/x.md"):
        (tmp_path / name).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / name).write_text("")
    assert misplaced_docs(tmp_path) == ["bench.json", "notes", "img/table.csv"]


def test_relative_links_of_the_docs_point_at_files_that_exist():
    import re

    pages = [REPO / "README.md", REPO / "leaderboard" / "README.md", *sorted((REPO / "docs").glob("*.md"))]
    broken = []
    for page in pages:
        for target in re.findall(r"\]\(([^)\s]+)\)", page.read_text()):
            path = target.split("#")[0]
            if path and not re.match(r"[a-z]+:", path) and not (page.parent / path).exists():
                broken.append(f"{page.relative_to(REPO)} -> {target}")
    assert not broken, "\n".join(broken)
