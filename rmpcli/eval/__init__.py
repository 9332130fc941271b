"""Evaluation: metrics comparing reproduced and demonstrated paths."""
