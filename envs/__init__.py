"""The MultiView-* environments (installed as ``mvbench.envs``)."""
