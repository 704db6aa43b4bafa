"""Evaluation: scoring runs on a split (RMSE at 1-5 s, ...) and writing predictions."""
