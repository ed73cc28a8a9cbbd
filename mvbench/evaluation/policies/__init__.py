"""Evaluation protocols: a registry of the policies the harness trains on frozen features.

    policy_class("bc")          # -> mvbench.evaluation.policies.bc.BCPolicy
    PROTOCOLS                   # id -> "module:Class" (imported lazily)

A new protocol is a :class:`~mvbench.evaluation.policies.base.Policy` subclass plus one row here. An
*online* one (``online = True``: ``ppo``, ``sac``) is also handed a function that builds its training env.
"""

from __future__ import annotations

import importlib

from mvbench.errors import unknown
from mvbench.evaluation.policies.base import EpisodeFeatures, Policy

PROTOCOLS: dict[str, str] = {
    "bc": "mvbench.evaluation.policies.bc:BCPolicy",
    "diffusion": "mvbench.evaluation.policies.diffusion:DiffusionPolicy",
    "latent-prompt": "mvbench.evaluation.policies.latent_prompt:LatentPromptPolicy",
    "ppo": "mvbench.evaluation.policies.sb3:PPOPolicy",
    "ppo-bc": "mvbench.evaluation.policies.sb3:PPOFromBCPolicy",
    "sac": "mvbench.evaluation.policies.sb3:SACPolicy",
}

DEFAULT_PROTOCOL = "bc"


def policy_class(name: str) -> type[Policy]:
    if name not in PROTOCOLS:
        raise unknown("protocol", name, PROTOCOLS)
    module, _, cls = PROTOCOLS[name].partition(":")
    return getattr(importlib.import_module(module), cls)


__all__ = ["PROTOCOLS", "DEFAULT_PROTOCOL", "EpisodeFeatures", "Policy", "policy_class"]
