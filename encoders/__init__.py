"""Frozen visual encoders (installed as ``mvbench.encoders``).

The encoder contract, registry and methods are built in the encoders issue; this package exists
now so the design card's layout and the ``mvbench.encoders`` import name are fixed from the start.
"""
