"""`pipe view`: rerun recordings of episodes and evaluations (rerun-sdk 0.41)."""
