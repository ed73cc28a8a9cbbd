"""A sweep's result cells as one compressed file, ``cells.jsonl.gz``, that ``mvbench leaderboard`` reads like DIR.

A results directory holds one JSON file per cell (``DIR/cells/<cell_hash>.json``,
:mod:`mvbench.evaluation.results`); kept evidence holds the same rows as one archive:

- gzip (level 9, header mtime 0 and no file name, so the same cells give the same bytes) of
- UTF-8 text, one cell per line: the cell file's JSON object, compact (``","`` and ``":"``, ASCII
  escapes, keys in the file's order), each line ending in ``\\n``,
- sorted by cell file name (the ``cell_hash``); a cell found in several sources is kept once, from the first.

::

    from mvbench.reports.archive import iter_cells, pack_cells, unpack_cells
    pack_cells("runs/published", "docs/evidence/published-sweep/cells.jsonl.gz")  # DIR/cells/*.json -> one file
    rows = list(iter_cells("docs/evidence/published-sweep/cells.jsonl.gz"))       # the rows, in order
    unpack_cells("docs/evidence/published-sweep/cells.jsonl.gz", "runs/published") # back to DIR/cells/*.json

``mvbench leaderboard docs/evidence/published-sweep/cells.jsonl.gz`` builds the same tables as the
directory the archive was packed from; ``unpack_cells`` writes the files ``write_row`` wrote, byte for
byte, so a sweep resumes from them. Scripts call it as
``python -m mvbench.reports.archive pack SOURCE... --out FILE`` or ``unpack FILE --out DIR``.
"""

from __future__ import annotations

import argparse
import gzip
import io
import json
import os
import re
import sys
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import Any

from mvbench.errors import MvbenchError
from mvbench.evaluation.results import CELLS, LATER_FIELDS, ROW_FIELDS, _unrecorded, cell_path
from mvbench.storage import write_atomic

#: How an archive's name ends (a sweep's is ``cells.jsonl.gz``, beside its ``sweep-cost.jsonl``).
SUFFIX = ".jsonl.gz"


def is_archive(path: str | os.PathLike) -> bool:
    """Whether ``path`` is a cells archive (a file whose name ends in ``.jsonl.gz``)."""
    return Path(path).name.endswith(SUFFIX) and Path(path).is_file()


def _checked(row: Any, where: str) -> dict[str, Any]:
    if not isinstance(row, dict):
        raise MvbenchError(f"result cell {where} holds a JSON {type(row).__name__}, not a result row")
    if not isinstance(row.get("cell_hash"), str) or not re.fullmatch(r"[0-9A-Za-z_-]+", row["cell_hash"]):
        raise MvbenchError(f"result cell {where} has no cell_hash (a file name: letters, digits, '_', '-')")
    return row


def iter_cells(path: str | os.PathLike) -> Iterator[dict[str, Any]]:
    """Each cell row of the archive, as stored, in the archive's order.

    Raises:
        MvbenchError: the file is not a readable gzip of JSON lines, or a line is not a result row.
    """
    try:
        with gzip.open(path, "rt", encoding="utf-8") as f:
            lines = f.read().splitlines()
    except (OSError, EOFError, UnicodeDecodeError) as exc:
        raise MvbenchError(f"cells archive {str(path)!r} is not readable ({exc})") from None
    for i, line in enumerate(lines, 1):
        where = f"{str(path)!r} line {i}"
        try:
            row = json.loads(line)
        except json.JSONDecodeError as exc:
            raise MvbenchError(f"result cell {where} is not readable JSON ({exc})") from None
        yield _checked(row, where)


def finished_rows(path: str | os.PathLike) -> Iterator[dict[str, Any]]:
    """The archive's rows that :func:`~mvbench.evaluation.results.read_row` would read as finished cells:
    columns of a later schema than the row's read as None, rows lacking a column left out."""
    for row in iter_cells(path):
        for k in LATER_FIELDS:
            if _unrecorded(row, k):
                row[k] = None
        if all(k in row for k in ROW_FIELDS):
            yield row


def _dir_cells(root: Path) -> Iterator[tuple[str, dict[str, Any]]]:
    cells = root / CELLS
    if not cells.is_dir():
        raise MvbenchError(f"no {CELLS}/ folder under {str(root)!r} to pack")
    for path in sorted(cells.glob("*.json")):
        try:
            row = json.loads(path.read_text())
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise MvbenchError(f"result cell {str(path)!r} is not readable JSON ({exc})") from None
        yield path.name, _checked(row, repr(str(path)))


def _source_cells(source: str | os.PathLike) -> Iterator[tuple[str, dict[str, Any]]]:
    if is_archive(source):
        return ((f"{row['cell_hash']}.json", row) for row in iter_cells(source))
    if Path(source).is_dir():
        return _dir_cells(Path(source))
    raise MvbenchError(f"{str(source)!r} is neither a results directory nor a cells archive (*{SUFFIX})")


def _pack(sources: str | os.PathLike | Iterable[str | os.PathLike]) -> tuple[bytes, int]:
    if isinstance(sources, (str, os.PathLike)):
        sources = [sources]
    cells: dict[str, dict[str, Any]] = {}
    for source in sources:
        for name, row in _source_cells(source):
            cells.setdefault(name, row)
    text = "".join(json.dumps(cells[name], separators=(",", ":")) + "\n" for name in sorted(cells))
    buf = io.BytesIO()
    with gzip.GzipFile(filename="", mode="wb", fileobj=buf, compresslevel=9, mtime=0) as f:
        f.write(text.encode("utf-8"))
    return buf.getvalue(), len(cells)


def pack_cells(sources: str | os.PathLike | Iterable[str | os.PathLike], out: str | os.PathLike) -> int:
    """Write the archive of the cells of ``sources`` to ``out`` (atomically); returns the number of cells.

    A source is a results directory (its ``cells/*.json``) or an archive. ``out`` may be one of the
    sources: packing an archive with a directory of new cells adds them to it.

    Raises:
        MvbenchError: a source is missing, a cell file is not a result row, or there is no cell at all.
    """
    if not Path(out).name.endswith(SUFFIX):
        raise MvbenchError(f"a cells archive's name ends in {SUFFIX}, not {str(out)!r}")
    data, n = _pack(sources)
    if not n:
        raise MvbenchError("no result cells to pack")
    write_atomic(out, data)
    return n


def unpack_cells(archive: str | os.PathLike, root: str | os.PathLike, overwrite: bool = False) -> int:
    """Write each cell of ``archive`` to ``root/cells/<cell_hash>.json`` as ``write_row`` writes it.

    A cell file already there is kept unless ``overwrite``. Returns the number of files written.
    """
    written = 0
    for row in iter_cells(archive):
        path = cell_path(root, row["cell_hash"])
        if overwrite or not path.exists():
            write_atomic(path, json.dumps(row, indent=2))
            written += 1
    return written


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m mvbench.reports.archive", description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    sp = sub.add_parser("pack", help="pack results directories' (or archives') cells into one archive")
    sp.add_argument("sources", nargs="+")
    sp.add_argument("--out", required=True, help=f"the archive to write (*{SUFFIX})")
    sp = sub.add_parser("unpack", help="write an archive's cells to DIR/cells/<cell_hash>.json")
    sp.add_argument("archive")
    sp.add_argument("--out", required=True, help="results directory")
    args = ap.parse_args(argv)
    try:
        if args.cmd == "pack":
            print(f"packed {pack_cells(args.sources, args.out)} cells into {args.out}")
        else:
            print(f"wrote {unpack_cells(args.archive, args.out)} cells into {Path(args.out) / CELLS}")
    except MvbenchError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
