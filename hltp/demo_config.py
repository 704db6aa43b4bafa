"""The options of ``hltp demo`` (:func:`hltp.demo.run_demo`).

A module of its own, importing nothing of the pipeline, so that ``hltp --help``
shows the defaults without importing torch.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass
class DemoConfig:
    minutes: float = 2.0
    lanes: int = 3
    seed: int = 0
    epochs: int = 3
    batch_size: int = 32
    lr: float = 3e-3
    max_train_samples: int = 8000
    max_val_samples: int = 500
    max_eval_samples: int = 2000
    cslstm_epochs: int = 6  # CS-LSTM's first half is MSE pre-training, as its authors' 5 of 8
    progress: bool = True
