"""The MultiView-* environments (installed as ``mvbench.envs``): one folder per backend, one contract.

:mod:`mvbench.envs.contract` defines what every env is (:class:`TaskSpec`, :class:`MultiViewEnv`);
:mod:`mvbench.envs.registry` holds every registered task. Backends: ``metaworld/`` (Meta-World),
``robosuite/`` (robosuite), ``fetch/`` (gymnasium-robotics' Fetch) and ``navigation/``
(``MultiView-SocialNav-v0``, simulated by mvbench itself).
"""
