"""How much each experiment trains and scores: one typed :class:`Budget` per ``--budget``.

- ``tiny``: seconds per experiment (the CI test): toy model sizes, a few dozen samples,
  one epoch, two seeds so the seed-spread code path runs.
- ``cpu``: ``hltp experiment all`` on a CPU of a few cores: the paper's model
  sizes on a seeded subset of 16,000 training samples for 2 epochs, two seeds.
- ``paper``: the package's full recipe (:class:`hltp.training.run_config.TrainConfig` defaults:
  Adam, cosine 1e-3 -> 1e-5, batch 256 as the paper states; 10 epochs, which the paper does not
  state), all samples, three seeds (the paper states no seed count), every test sample. The
  paper's configuration itself (no anchor, its decoder, loss form and restarts) is
  ``--preset paper`` (:mod:`hltp.training.presets`), which any budget takes.

>>> BUDGETS["tiny"].train_overrides("teacher")[:2]
['train.max_train_samples=48', 'train.max_val_samples=16']
>>> get_budget("paper").batch_size
256
"""

from __future__ import annotations

from dataclasses import dataclass, field

from hltp.errors import UserError
from hltp.training.run_config import TrainConfig

_PAPER = TrainConfig()

# Toy sizes for the tiny budget; the other budgets keep the model defaults.
TINY_MODEL_OVERRIDES: dict[str, tuple[str, ...]] = {
    "teacher": ("temporal.embed=8", "temporal.hidden=8", "temporal.heads=1", "spatial.channels=8",
                "spatial.heads=1", "spatial.head_features=4", "itransformer.d_model=8",
                "itransformer.heads=1", "itransformer.ff=8", "itransformer.layers=1", "decoder.hidden=8"),
    "student": ("hidden=8", "recurrent_hidden=8", "encoding=8", "decoder.hidden=8"),
    "cslstm": ("input_embedding_size=8", "encoder_size=8", "decoder_size=8", "dyn_embedding_size=8",
               "soc_conv_depth=8"),
}


@dataclass(frozen=True)
class MeasureConfig:
    """How energy and latency are measured (:func:`hltp.experiments.measure.measure_run`)."""

    energy_samples: int = 256                    # test samples whose operations are counted
    backends: tuple[str, ...] = ("eager", "onnxruntime")
    warmup: int = 3
    repeats: int = 30                            # timed batch-1 calls per backend
    throughput_repeats: int = 3                  # timed batch-256 calls per backend


@dataclass(frozen=True)
class Budget:
    name: str
    epochs: int
    batch_size: int
    lr: float
    max_train_samples: int     # per epoch, a seeded subset; 0 = all
    max_val_samples: int       # 0 = all
    max_eval_samples: int      # test samples scored (seeded subset, the same for every model); 0 = all
    seeds: int                 # default number of seeds (0, 1, ...)
    measure: MeasureConfig     # energy and latency of the complexity and efficiency tables
    model_overrides: dict[str, tuple[str, ...]] = field(default_factory=dict)

    def train_overrides(self, kind: str) -> list[str]:
        """``--set`` items of a training run of ``kind`` under this budget."""
        items = [f"train.max_train_samples={self.max_train_samples}",
                 f"train.max_val_samples={self.max_val_samples}", f"train.lr={self.lr:g}"]
        if kind == "cslstm":  # CS-LSTM's MSE pre-training: 5 of its authors' 8 epochs, scaled
            items.append(f"objective.loss.pretrain_epochs={max(1, round(self.epochs * 5 / 8))}")
        return items + [f"model.{o}" for o in self.model_overrides.get(kind, ())]


BUDGETS: dict[str, Budget] = {
    "tiny": Budget("tiny", epochs=1, batch_size=16, lr=3e-3, max_train_samples=48, max_val_samples=16,
                   max_eval_samples=64, seeds=2,
                   measure=MeasureConfig(energy_samples=8, backends=("eager",), warmup=1, repeats=3,
                                         throughput_repeats=1), model_overrides=TINY_MODEL_OVERRIDES),
    "cpu": Budget("cpu", epochs=2, batch_size=64, lr=2e-3, max_train_samples=16000, max_val_samples=1000,
                  max_eval_samples=4000, seeds=2,
                  measure=MeasureConfig(energy_samples=128)),
    "paper": Budget("paper", epochs=_PAPER.epochs, batch_size=_PAPER.batch_size, lr=_PAPER.lr,
                    max_train_samples=0, max_val_samples=0, max_eval_samples=0, seeds=3,
                    measure=MeasureConfig(backends=("eager", "compile", "onnxruntime"), warmup=10, repeats=50,
                                          throughput_repeats=10)),
}


def get_budget(name: str) -> Budget:
    if name not in BUDGETS:
        raise UserError(f"unknown budget {name!r}; known: {', '.join(BUDGETS)}")
    return BUDGETS[name]
