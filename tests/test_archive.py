"""A sweep's cells as one archive (mvbench.reports.archive): lossless, byte-reproducible, read as a directory."""

import gzip
import json

import pandas as pd
import pytest
from test_leaderboard import all_rows as leaderboard_rows

from mvbench.errors import MvbenchError
from mvbench.evaluation.results import CELLS, ROW_FIELDS, write_row
from mvbench.reports.archive import iter_cells, pack_cells, unpack_cells
from mvbench.reports.leaderboard import load_rows, write_leaderboard


def all_rows():
    """test_leaderboard's 16 made-up cells, with any column a later schema adds as not recorded."""
    return [dict.fromkeys(ROW_FIELDS) | row for row in leaderboard_rows()]


def write_cells(root, rows):
    for row in rows:
        write_row(root, row)
    return root


@pytest.fixture
def results(tmp_path):
    return write_cells(tmp_path / "eval", all_rows())


def _files(root):
    return {p.name: p.read_bytes() for p in sorted((root / CELLS).glob("*.json"))}


def test_pack_then_iter_gives_the_directory_cells_in_file_name_order(tmp_path, results):
    archive = tmp_path / "cells.jsonl.gz"
    assert pack_cells(results, archive) == 16
    expected = [json.loads(b) for b in _files(results).values()]
    got = list(iter_cells(archive))
    assert got == expected
    assert [list(r) for r in got] == [list(r) for r in expected]  # keys in the files' order
    # the documented format: gzip of one compact JSON object per line
    lines = gzip.decompress(archive.read_bytes()).decode().splitlines()
    assert lines == [json.dumps(r, separators=(",", ":")) for r in expected]


def test_packing_twice_gives_identical_bytes(tmp_path, results):
    again = write_cells(tmp_path / "again", reversed(all_rows()))  # other write order, other file times
    a, b = tmp_path / "a.jsonl.gz", tmp_path / "sub" / "b.jsonl.gz"
    pack_cells(results, a)
    pack_cells(again, b)
    assert a.read_bytes() == b.read_bytes()
    assert a.read_bytes()[4:8] == b"\0\0\0\0"  # gzip header mtime fixed at 0


def test_unpack_writes_the_files_the_writer_wrote(tmp_path, results):
    archive = tmp_path / "cells.jsonl.gz"
    pack_cells(results, archive)
    out = tmp_path / "restored"
    assert unpack_cells(archive, out) == 16
    assert _files(out) == _files(results)
    assert unpack_cells(archive, out) == 0  # files already there are kept


def test_load_rows_and_the_tables_of_an_archive_equal_the_directory(tmp_path, results):
    archive = tmp_path / "cells.jsonl.gz"
    pack_cells(results, archive)
    pd.testing.assert_frame_equal(load_rows([archive]), load_rows([results]))
    from_dir = write_leaderboard([results], tmp_path / "lb-dir", name="t", plots=False)
    from_archive = write_leaderboard([archive], tmp_path / "lb-archive", name="t", plots=False)
    assert [p.name for p in from_dir] == [p.name for p in from_archive]
    for d, a in zip(from_dir, from_archive, strict=True):
        if d.suffix != ".png":  # plots: byte equality is matplotlib's, not ours
            assert d.read_bytes() == a.read_bytes(), d.name


def test_archive_and_directory_merge_with_the_first_winning(tmp_path, results):
    rows = all_rows()
    archive = tmp_path / "half.jsonl.gz"
    pack_cells(write_cells(tmp_path / "half", rows[:8]), archive)
    rest = write_cells(tmp_path / "rest", rows[8:])
    pd.testing.assert_frame_equal(load_rows([archive, rest]), load_rows([results]))
    # packing an archive with a directory of new cells adds them, in place
    assert pack_cells([rest, archive], archive) == 16
    pack_cells(results, tmp_path / "all.jsonl.gz")
    assert archive.read_bytes() == (tmp_path / "all.jsonl.gz").read_bytes()


def test_bad_archives_and_sources_are_one_clear_error(tmp_path, results):
    bad = tmp_path / "bad.jsonl.gz"
    bad.write_bytes(gzip.compress(b'{"cell_hash": "x"}\n[1, 2]\n'))
    with pytest.raises(MvbenchError, match="line 2 holds a JSON list"):
        load_rows([bad])
    bad.write_bytes(gzip.compress(b'{"cell_hash": "../elsewhere"}\n'))
    with pytest.raises(MvbenchError, match="line 1 has no cell_hash"):
        unpack_cells(bad, tmp_path / "restored")
    bad.write_bytes(b"not gzip")
    with pytest.raises(MvbenchError, match="not readable"):
        list(iter_cells(bad))
    with pytest.raises(MvbenchError, match="does not exist"):
        load_rows([tmp_path / "missing.jsonl.gz"])
    with pytest.raises(MvbenchError, match="name ends in .jsonl.gz"):
        pack_cells(results, tmp_path / "cells.gz")
    (results / CELLS / "broken.json").write_text("{")
    with pytest.raises(MvbenchError, match="broken.json"):
        pack_cells(results, tmp_path / "x.jsonl.gz")
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(MvbenchError, match="no cells/ folder"):
        pack_cells(empty, tmp_path / "x.jsonl.gz")
