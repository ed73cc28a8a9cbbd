"""Diagnostics: probes, benches, render fidelity, and pictures of views and rollouts."""
