"""write_atomic: readers see all or nothing, and the file gets ordinary permissions (0666 less the umask)."""

import os
import stat

import pytest

from mvbench.storage import write_atomic


@pytest.mark.parametrize("umask", [0o022, 0o002, 0o077])
def test_written_files_get_the_permissions_of_an_ordinary_new_file(tmp_path, umask):
    old = os.umask(umask)
    try:
        write_atomic(tmp_path / "out" / "table.md", "| a |\n")
        with open(tmp_path / "plain.txt", "w") as f:  # what open() gives under the same umask
            f.write("x")
    finally:
        os.umask(old)
    mode = stat.S_IMODE((tmp_path / "out" / "table.md").stat().st_mode)
    assert mode == 0o666 & ~umask == stat.S_IMODE((tmp_path / "plain.txt").stat().st_mode), oct(mode)
    assert (tmp_path / "out" / "table.md").read_text() == "| a |\n"
    assert [p.name for p in (tmp_path / "out").iterdir()] == ["table.md"]  # no temp file left
