"""Data: the dataset format, collecting and re-rendering demos, loading them, and the frozen features computed from them."""
