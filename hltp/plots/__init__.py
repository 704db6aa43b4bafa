"""Figures: training curves, trajectories and mixture heat maps, and the figures of trained runs."""
