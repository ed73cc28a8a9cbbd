"""MV-MAE's ablations from its paper, as encoders of their own (issue "Each paper's headline claim").

* ``mv-mae-front-left-right`` (Figure 6): pretrained on the front, left and right cameras instead of front and
  wrist; the policy still sees the front camera alone.
* ``mv-mae-mask50``, ``mv-mae-mask75``, ``mv-mae-mask95`` (Figure 7b): the share of tokens masked, 0.5, 0.75 and
  0.95, against the CPU default's 0.9 (``mv-mae``); the paper's best is 0.95.

Each is :class:`~mvbench.encoders.mvmae.MVMAEEncoder` with one setting changed, everything else (the CPU budget,
the GPU preset but for that setting) shared, and an id of its own, so its checkpoints, features and cells are
its own. ``leaderboard/claims.yaml`` compares them.
"""

from __future__ import annotations

from typing import Any, ClassVar

from mvbench.encoders.mvmae import MVMAEEncoder


class MVMAEFrontLeftRightEncoder(MVMAEEncoder):
    """MV-MAE pretrained on ``front``, ``left`` and ``right`` (three orbit cameras, no wrist)."""

    id = "mv-mae-front-left-right"
    code_version = 1
    pretrain_views: ClassVar[tuple[str, ...]] = ("front", "left", "right")
    """The views of its default checkpoint's demos (:func:`mvbench.train.quick.pretrain_data` reads it)."""


class _MaskRatio(MVMAEEncoder):
    """MV-MAE whose share of masked tokens defaults to :attr:`mask_ratio_default` (the GPU preset's too)."""

    mask_ratio_default: ClassVar[float]

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        base = MVMAEEncoder.gpu_settings
        cls.gpu_settings = {**base, "config": {**base["config"], "mask_ratio": cls.mask_ratio_default}}

    @classmethod
    def from_demos(cls, demos, **config: Any) -> MVMAEEncoder:
        config.setdefault("mask_ratio", cls.mask_ratio_default)
        return super().from_demos(demos, **config)


class MVMAEMask50Encoder(_MaskRatio):
    """MV-MAE masking 50% of the tokens."""

    id = "mv-mae-mask50"
    code_version = 1
    mask_ratio_default = 0.5


class MVMAEMask75Encoder(_MaskRatio):
    """MV-MAE masking 75% of the tokens."""

    id = "mv-mae-mask75"
    code_version = 1
    mask_ratio_default = 0.75


class MVMAEMask95Encoder(_MaskRatio):
    """MV-MAE masking 95% of the tokens (the paper's setting)."""

    id = "mv-mae-mask95"
    code_version = 1
    mask_ratio_default = 0.95
