"""Reports: the leaderboard tables and plots derived from result cells, and their aggregate statistics."""
