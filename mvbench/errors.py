"""The one error type mvbench raises for bad user input.

Every message is a single line that names the bad value and the valid choices, so the CLI can
print it as it is and exit non-zero (``mvbench: error: ...``).
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable


class MvbenchError(ValueError):
    """Bad input from the user: unknown id, invalid range, conflicting output directory, ..."""


def unknown(kind: str, value: object, choices: Iterable[str]) -> MvbenchError:
    """An ``unknown <kind>`` error with a "did you mean" hint and the list of valid choices."""
    choices = sorted(choices)
    close = difflib.get_close_matches(str(value), choices, n=1)
    hint = f" (did you mean {close[0]!r}?)" if close else ""
    return MvbenchError(f"unknown {kind} {value!r}{hint}; valid choices: {', '.join(choices)}")
