"""Print the README's quick-start commands, one per line: the first ```bash block after "## Quick start",
each line without its trailing ``# comment``. .ci/run runs exactly these; tests/test_readme.py checks them."""

from __future__ import annotations

import re
import sys
from pathlib import Path


def quickstart_commands(readme: str) -> list[str]:
    section = readme.split("## Quick start", 1)[1]
    block = re.search(r"```bash\n(.*?)```", section, re.S)
    if block is None:
        raise SystemExit("README.md: no ```bash block after '## Quick start'")
    lines = (re.sub(r"\s+#\s.*$", "", line).strip() for line in block.group(1).splitlines())
    return [line for line in lines if line]


if __name__ == "__main__":
    print("\n".join(quickstart_commands(Path(sys.argv[1]).read_text())))
