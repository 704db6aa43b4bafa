"""Training: the run config, objectives and KDM distillation, the trainer, runs and checkpoints."""
