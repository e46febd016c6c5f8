"""Synthetic tasks with a known reward, for tests and the paper's experiments (Sec. IV)."""
