"""Dataset readers: NGSIM, highD, .mat sets and any CSV, normalised to one schema."""
