"""Evaluation: the harness (``mvbench evaluate``), closed-loop episodes, frozen encoders, policies, result cells and sweeps."""
