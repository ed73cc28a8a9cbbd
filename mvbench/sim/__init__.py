"""Simulation and rendering: GL backends, cameras and their jitter, the multi-view renderer and its low-triangle render model."""
