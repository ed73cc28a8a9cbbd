"""The leaderboard derived from result files: pooling, interval, determinism, plots, errors."""

import csv
import io
import json

import matplotlib.image
import pytest

from mvbench.errors import MvbenchError
from mvbench.evaluation.results import ROW_FIELDS, wilson, write_row
from mvbench.reports.leaderboard import SUMMARY_FIELDS, format_table, load_rows, summarise, write_leaderboard
from mvbench.storage import stable_hash

ENV = "MultiView-ButtonPress-v0"
VIEWS = {"front": (0.0, 0.0), "left": (0.0, 90.0), "front@+30": (30.0, 30.0), "front@+60": (60.0, 60.0)}
# (encoder, seed, eval view) -> successes out of N; enc-a on front pools to 8/10, std of (1.0, 0.6)
N = 5
SUCCESSES = {
    ("enc-a", 0): {"front": 5, "left": 1, "front@+30": 4, "front@+60": 2},
    ("enc-a", 1): {"front": 3, "left": 0, "front@+30": 3, "front@+60": 1},
    ("enc-b", 0): {"front": 4, "left": 2, "front@+30": 4, "front@+60": 3},
    ("enc-b", 1): {"front": 4, "left": 2, "front@+30": 3, "front@+60": 3},
}


def make_row(encoder, seed, eval_view, successes, n=N, train_views="front", **over):
    offset, shift = VIEWS[eval_view]
    config = {"env": ENV, "encoder": encoder, "weights_hash": f"w-{encoder}", "protocol": "bc",
              "train_views": train_views, "eval_view": eval_view, "train_jitter": "none", "eval_jitter": "none",
              "azimuth_offset": offset, "seed": seed, "demos": 10, "budget": 200, "n": n, "width": 64,
              "quality": "fast", "harness_version": 1, "encoder_version": f"{encoder}=1",
              "policy_version": "BCPolicy=1,Policy=1"} | over  # fmt: skip
    lo, hi = wilson(successes, n)
    # every column a later schema adds, as not recorded (this row is schema 1)
    return dict.fromkeys(ROW_FIELDS) | config | {
        "env_version": "v0", "shift_deg": shift, "successes": successes, "success": successes / n, "ci_low": lo,
        "ci_high": hi, "auc": None, "max": None, "last4": None, "mean_length": 42.0, "mvbench_version": "0.1.0",
        "git_sha": "abc", "cpu_model": "a test CPU", "cpu_capability": "AVX2", "config_hash": stable_hash(config),
        "cell_hash": stable_hash(config),
        "date": "2025-01-01T00:00:00+00:00", "wall_s": 1.5, "schema": 1, "config": config, "curve": [0.1, 0.2],
    }  # fmt: skip


def all_rows():
    return [make_row(enc, seed, view, k) for (enc, seed), views in SUCCESSES.items() for view, k in views.items()]


@pytest.fixture
def results(tmp_path):
    root = tmp_path / "eval"
    for row in all_rows():
        write_row(root, row)
    return root


def per_checkpoint(md):
    """The per-cell tables of ``{name}.md``: after the verdicts' summary and compact table, before the aggregates."""
    return md.split("\n## Success per checkpoint\n")[1].split("\n## Aggregates over runs")[0]


def _summary_row(summary, encoder, eval_view):
    sel = summary[(summary.encoder == encoder) & (summary.eval_view == eval_view)]
    assert len(sel) == 1
    return sel.iloc[0]


def test_pooled_counts_and_wilson(results):
    cells = load_rows([results])
    assert len(cells) == 16 and list(cells.columns[: len(ROW_FIELDS)]) == list(ROW_FIELDS)
    summary = summarise(cells)
    assert list(summary.columns) == list(SUMMARY_FIELDS) and len(summary) == 8
    r = _summary_row(summary, "enc-a", "front")
    assert (r.n, r.successes, r.n_seeds, r.seeds) == (10, 8, 2, "0,1")
    assert r.success == pytest.approx(0.8)
    # The textbook Wilson 95% interval of 8/10, not the mean of the two seeds' intervals.
    assert (r.ci_low, r.ci_high) == pytest.approx((0.4902, 0.9433), abs=1e-4)
    assert r.success_seed_std == pytest.approx(0.2828427, abs=1e-6)
    z = _summary_row(summary, "enc-a", "left")
    assert (z.successes, z.n) == (1, 10) and z.shift_deg == 90.0
    zero = summarise([make_row("enc-c", 0, "left", 0, n=20)]).iloc[0]
    assert zero.ci_low == 0.0 and zero.ci_high == pytest.approx(3.8415 / 23.8415, abs=1e-4)
    assert zero.n_seeds == 1 and zero.success_seed_std != zero.success_seed_std  # NaN for one seed


def test_duplicate_cells_across_dirs_count_once(tmp_path, results):
    other = tmp_path / "copy"
    for row in all_rows()[:4]:  # enc-a seed 0, again
        write_row(other, row)
    write_row(other, make_row("enc-a", 2, "front", 0))  # a genuinely new seed
    summary = summarise(load_rows([results, other]))
    r = _summary_row(summary, "enc-a", "front")
    assert (r.n, r.successes, r.seeds) == (15, 8, "0,1,2")
    assert len(load_rows([other, results])) == 17


def test_outputs_deterministic_and_complete(tmp_path, results):
    a = write_leaderboard([results], tmp_path / "a")
    b = write_leaderboard([results], tmp_path / "b", name="results")
    names = [p.name for p in a]
    assert names == ["results.csv", "results-summary.csv", "results.md", "results-runs.csv", "results-aggregate.csv",
                     "results-improvement.csv", "results-profiles.csv", "results-verdicts.csv",
                     "results-verdicts.md", "results-heatmap-enc-a.png",
                     "results-heatmap-enc-b.png", "results-shift.png", "results-intervals.png",
                     "results-profiles.png"]  # fmt: skip
    for pa, pb in zip(a, b):
        if pa.suffix in (".csv", ".md"):
            assert pa.read_bytes() == pb.read_bytes(), pa.name
        else:
            assert pa.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
            img = matplotlib.image.imread(pa)
            assert img.ndim == 3 and img.shape[0] > 100 and img.shape[1] > 100
    rows = list(csv.DictReader(io.StringIO(a[0].read_text())))
    assert list(rows[0]) == list(ROW_FIELDS) and len(rows) == 16  # extra keys (config, curve) left out
    assert [(r["encoder"], r["eval_view"], r["seed"]) for r in rows[:3]] == [
        ("enc-a", "front", "0"), ("enc-a", "front", "1"), ("enc-a", "left", "0")]  # fmt: skip
    assert [r["eval_view"] for r in rows[:8:2]] == ["front", "left", "front@+30", "front@+60"]
    summary_rows = list(csv.DictReader(io.StringIO(a[1].read_text())))
    assert list(summary_rows[0]) == list(SUMMARY_FIELDS) and len(summary_rows) == 8
    md = per_checkpoint(a[2].read_text())
    header = next(line for line in md.splitlines() if line.startswith("| encoder"))
    assert header == "| encoder | front (0°) | front@+30 (30°) | front@+60 (60°) | left (90°) |"  # by shift
    assert "| enc-a | 0.80 [0.49, 0.94] | 0.70 [0.40, 0.89] | 0.30 [0.11, 0.60] | 0.10 [0.02, 0.40] |" in md
    assert f"\n### {ENV} · bc · train `front`" in md


def test_same_output_whatever_the_order_rows_were_written(tmp_path):
    first, second = tmp_path / "x", tmp_path / "y"
    for row in all_rows():
        write_row(first, row)
    for row in reversed(all_rows()):
        write_row(second, row)
    a = write_leaderboard(first, tmp_path / "a", plots=False)
    b = write_leaderboard(second, tmp_path / "b", plots=False)
    assert not any(p.suffix == ".png" for p in a) and len(a) == 9
    assert [p.read_bytes() for p in a[:7]] == [p.read_bytes() for p in b[:7]]  # the tables, aggregates included


def test_stale_plots_are_removed_and_no_shift_plot_for_one_condition(tmp_path, results):
    out = tmp_path / "out"
    write_leaderboard(results, out)
    (out / "results-heatmap-gone.png").write_bytes(b"old")
    only = tmp_path / "only"
    write_row(only, make_row("enc-b", 0, "left", 3))
    paths = write_leaderboard(only, out)
    pngs = ["results-heatmap-enc-b.png", "results-intervals.png", "results-profiles.png"]
    assert [p.name for p in paths][9:] == pngs  # one condition: nothing to draw against shift
    assert sorted(p.name for p in out.glob("*.png")) == sorted(pngs)


def test_shift_plot_covers_named_views_that_are_not_azimuth_offsets(tmp_path):
    root = tmp_path / "r"
    for seed in (0, 1):
        write_row(root, make_row("enc-a", seed, "front", 4))
        write_row(root, make_row("enc-a", seed, "left", 1))  # 90° away, but no azimuth offset of `front`
    assert "results-shift.png" in [p.name for p in write_leaderboard(root, tmp_path / "o")]


def test_format_table_lists_every_encoder_and_view(results):
    cells = load_rows([results])
    text = format_table(cells)
    for word in ["enc-a [bc, front]", "enc-b [bc, front]", "front@+30", "front@+60", "left", "shift 90°", ENV]:
        assert word in text
    assert max(map(len, text.splitlines())) <= 100
    assert "0.80 [0.49,0.94]" in text or "0.80 ±0.23" in text
    assert format_table(summarise(cells)) == text == format_table([json.loads(json.dumps(r)) for r in all_rows()])
    narrow = format_table(cells, width=60)
    assert max(map(len, narrow.splitlines())) <= 60 and "front@+60" in narrow and "±" in narrow


def test_several_train_views_and_extras_get_their_own_rows(tmp_path):
    root = tmp_path / "r"
    write_row(root, make_row("enc-a", 0, "front", 4))
    write_row(root, make_row("enc-a", 0, "left", 2, train_views="front,left"))
    write_row(root, make_row("enc-a", 0, "left", 1, eval_jitter="small-heldout"))
    text = format_table(load_rows(root))
    assert "enc-a [bc, front,left]" in text and "eval_jitter=small-heldout" in text
    md = per_checkpoint(write_leaderboard(root, tmp_path / "o")[2].read_text())
    assert md.count("\n### ") == 3  # (front, none), (front, small-heldout), (front,left, none)


def test_cells_differing_only_in_quality_or_code_version_are_not_pooled(tmp_path):
    root = tmp_path / "r"
    write_row(root, make_row("enc-a", 0, "front", 4))
    write_row(root, make_row("enc-a", 0, "front", 1, quality="full"))
    write_row(root, make_row("enc-a", 0, "front", 2, harness_version=2))
    write_row(root, make_row("enc-a", 0, "front", 3, encoder_version="enc-a=2"))
    cells = load_rows(root)
    assert sorted(cells["quality"]) == ["fast", "fast", "fast", "full"]
    summary = summarise(cells)
    assert sorted(summary["successes"]) == [1, 2, 3, 4] and set(summary["cells"]) == {1}
    assert sorted(summary["quality"]) == ["fast", "fast", "fast", "full"]
    text = format_table(cells)
    assert "quality=full" in text and "harness_version=2" in text and "encoder_version=enc-a=2" in text
    out = write_leaderboard(root, tmp_path / "o")
    assert "quality" in out[0].read_text().splitlines()[0].split(",")
    md = per_checkpoint(out[2].read_text())
    assert md.count("\n### ") == 3  # fast, full, harness 2; the encoder's two code versions are two rows
    assert "`full` quality" in md and "0.20 [" in md and "0.60 [" in md and "0.80 [" in md and "0.40 [" in md


@pytest.mark.parametrize("kind", ["empty", "missing", "incomplete"])
def test_no_result_cells_is_one_clear_error(tmp_path, kind):
    root = tmp_path / "runs"
    if kind != "missing":
        (root / "cells").mkdir(parents=True)
    if kind == "incomplete":
        (root / "cells" / "abc.json").write_text('{"env": "x"}')
    with pytest.raises(MvbenchError) as err:
        write_leaderboard([root], tmp_path / "out")
    msg = str(err.value)
    assert str(root) in msg and "\n" not in msg
    assert ("does not exist" if kind == "missing" else "no finished result cells under") in msg
    assert not (tmp_path / "out").exists()


def test_a_heatmap_has_a_row_per_env_and_checkpoint_and_a_column_per_condition():
    """Checkpoints over pretraining seeds and two envs become rows of one matrix, named by env and seed;
    a held-out eval jitter is a column beside its view's `none`, and columns go by shift."""
    from mvbench.reports.leaderboard_plots import _heatmap_grid

    rows = []
    for env in ("MultiView-DrawerOpen-v0", ENV):
        for ps in (1, 0):
            w = f"w-{env}-{ps}"
            rows += [make_row("enc-a", 0, "front@+30", ps, env=env, weights_hash=w, pretrain_seed=ps),
                     make_row("enc-a", 0, "front", 2 + ps, env=env, weights_hash=w, pretrain_seed=ps),
                     make_row("enc-a", 0, "front", 4, env=env, weights_hash=w, pretrain_seed=ps,
                              eval_jitter="small-heldout")]  # fmt: skip
    labels, cols, grid = _heatmap_grid(summarise(rows).to_dict("records"))
    assert labels == ["ButtonPress · seed 0", "ButtonPress · seed 1", "DrawerOpen · seed 0", "DrawerOpen · seed 1"]
    assert [c.split("\n")[:2] for c in cols] == [["front", "0°"], ["front", "small-heldout"], ["front@+30", "30°"]]
    assert grid[1] == [3 / N, 4 / N, 1 / N] and grid[2] == [2 / N, 4 / N, 0.0]


@pytest.mark.parametrize("name", ["published", "socialnav"])
def test_the_kept_cells_regenerate_the_published_tables_byte_for_byte(tmp_path, name):
    """leaderboard/README.md: `mvbench leaderboard docs/evidence/<name>-sweep/cells.jsonl.gz --out leaderboard
    --name <name>` regenerates the committed tables (the CSV and Markdown files; the plots are matplotlib's)."""
    from pathlib import Path

    repo = Path(__file__).resolve().parents[1]
    written = write_leaderboard([repo / "docs" / "evidence" / f"{name}-sweep" / "cells.jsonl.gz"], tmp_path, name=name,
                                plots=False)  # the tables are what is compared: the plots took 10 of its 17 s
    tables = [p for p in written if p.suffix in (".csv", ".md")]
    assert len(tables) == 9
    differ = [p.name for p in tables if p.read_bytes() != (repo / "leaderboard" / p.name).read_bytes()]
    assert not differ, f"regenerate them: mvbench leaderboard docs/evidence/{name}-sweep/cells.jsonl.gz --out leaderboard --name {name}"


def test_the_readme_quotes_the_generated_summary_of_the_published_table():
    """README's summary of leaderboard/published.md is the paragraph `mvbench leaderboard` wrote, word for word."""
    import re
    from pathlib import Path

    repo = Path(__file__).resolve().parents[1]
    quoted = re.search(r"<!-- summary:published -->\n(.*?)<!-- /summary:published -->", (repo / "README.md").read_text(),
                       re.S)  # fmt: skip
    assert quoted, "README.md lost its <!-- summary:published --> block"
    quote = [line[2:] for line in quoted.group(1).strip().splitlines()]
    page = (repo / "leaderboard" / "published.md").read_text()
    summary = page.split("## Summary", 1)[1].split("\n## ", 1)[0]
    generated = [p for p in summary.strip().split("\n\n") if p.startswith("**Success.**")]
    assert quote == generated, "copy the **Success.** paragraph of leaderboard/published.md's Summary into README.md"
