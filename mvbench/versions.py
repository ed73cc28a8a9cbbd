"""The versions every cache key and result cell carries, so that nothing computed by older code is reused."""

from __future__ import annotations

HARNESS_VERSION = 3
"""Version of the code between an env id and a number, outside the encoder and policy classes:
collecting and re-rendering demos, rendering, cameras and jitter, the experts, feature extraction,
pretraining, policy training and closed-loop evaluation (the guarded list is in tests/test_identity.py).
Bump it when a change there can move a number: demos, features, default checkpoints and cells are all
keyed by it, so nothing computed by the old code is reused. leaderboard/README.md has the rule."""


def code_version(cls: type) -> str:
    """The code version of an encoder or policy class: the ``code_version`` of every class in its MRO
    that sets one itself, most derived first, e.g. ``"MAEEncoder=1,FrozenEncoder=1"``.

    Each class owns its number, so bumping a base class (shared preprocessing, say) changes the
    version of every class built on it, and a subclass's own bump changes only its own.
    """
    return ",".join(f"{c.__name__}={vars(c)['code_version']}" for c in cls.__mro__ if "code_version" in vars(c))
