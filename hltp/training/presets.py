"""Named configurations: ``--preset paper``, the paper's configuration in one place.

A preset is a list of ``--set`` items per model kind, each with where it comes
from: the paper's text (quoted), or, where the paper is silent, the choice made
and why. It sits between the defaults and everything else
(defaults < preset < ``--config`` TOML < ``--set`` < flags), so a preset run can
still change any one value. The project's own improvements (the velocity anchor,
the one-shot decoder) stay the defaults; docs/departures.md lists each with the
switch that turns it off, and the preset turns them all off at once.

>>> preset_overrides("paper", "student")[:4]
('model.velocity_anchor=false', 'model.decoder.kind=lstm', 'model.readout=features', 'model.hist_steps=8')
>>> preset_overrides(None, "teacher")
()
>>> "train.batch_size=256" in preset_overrides("paper", "cslstm")
True
"""

from __future__ import annotations

from dataclasses import dataclass

from hltp.errors import UserError

PAPER_TEXT = "paper"    # the value is the paper's text (quoted in ``source``)
SILENT = "our choice"   # the paper is silent; ``source`` says what was chosen and why


@dataclass(frozen=True)
class PresetItem:
    item: str                  # a ``--set`` item, SECTION.KEY=VALUE
    kinds: tuple[str, ...]     # the model kinds it applies to
    basis: str                 # PAPER_TEXT or SILENT
    source: str                # the quote, or the choice and its reason


_PREDICTORS = ("teacher", "student")
_ALL = ("teacher", "student", "cslstm")

PAPER: tuple[PresetItem, ...] = (
    PresetItem("model.velocity_anchor=false", _ALL, PAPER_TEXT,
               "no constant-velocity anchor: the paper's decoder predicts the trajectory itself "
               "(Eq. 5-6); CS-LSTM's authors have none either"),
    PresetItem("model.decoder.kind=lstm", _PREDICTORS, PAPER_TEXT,
               "the multimodal decoder of CS-LSTM's lineage: 'the hidden states are processed through "
               "softmax activation and a MLP layer' read as the softmax maneuver heads and the Linear "
               "output layer after the LSTM, as in the authors' public HLTP code (docs/departures.md)"),
    PresetItem("model.readout=features", ("student",), PAPER_TEXT,
               "'We then compute the power spectrum W ... to serve as the output feature' (the FA-SNN's "
               "features go to the decoder, no spiking readout)"),
    PresetItem("model.hist_steps=8", ("student",), PAPER_TEXT, "the student's 'visual vectors S~ (T_obs = 8)'"),
    PresetItem("model.fut_steps=25", _ALL, PAPER_TEXT, "'predicting a 5-second future trajectory (T_f = 25)'"),
    PresetItem("model.hidden=128", ("student",), SILENT,
               "FA-SNN neurons: the paper gives only the student's total, 129.6 K parameters; H = 128, E = 64 "
               "and D = 80 give 127,194 (the gap: docs/departures.md)"),
    PresetItem("model.encoding=64", ("student",), SILENT, "the encoding E between the FA-SNN and the decoder"),
    PresetItem("model.decoder.hidden=80", ("student",), SILENT, "the student's decoder LSTM size D"),
    PresetItem("objective.loss.traj_nll=paper", _PREDICTORS, PAPER_TEXT,
               "L_traj = sum_t^T_f sum_c^C L^N(P_pred, P_gt) (Sec. Training), summed over steps and modes; "
               "the batch mean of that per-sample sum is our choice (the paper gives no batch reduction)"),
    PresetItem("objective.kdm.dis_traj=paper", ("student",), PAPER_TEXT,
               "L_dis = sum_t^T_f sum_c^C (L^M(P_stu, P_tea) + ...), the trajectory term summed over steps and "
               "modes like L_traj (batch mean: our choice)"),
    PresetItem("objective.loss.maneuver_loss=mse", _PREDICTORS, PAPER_TEXT,
               "'we adopt the Mean Squared Error (MSE) loss L_man'"),
    PresetItem("objective.kdm.log_var_lr_scale=1", ("student",), PAPER_TEXT,
               "KDM's sigma_t, sigma_m, sigma_s, sigma_d are 'learnable' beside W under the one Adam optimizer; "
               "the text gives them no learning rate of their own"),
    PresetItem("train.batch_size=256", _ALL, PAPER_TEXT, "'a training batch size of 256'"),
    PresetItem("train.lr=0.001", _ALL, PAPER_TEXT, "'learning rates ranging from 10^-3 to 10^-5' (Adam)"),
    PresetItem("train.lr_min=1e-05", _ALL, PAPER_TEXT, "'learning rates ranging from 10^-3 to 10^-5'"),
    PresetItem("train.restart_epochs=1", _ALL, SILENT,
               "'CosineAnnealingWarmRestarts for scheduling' implies restarts but gives no period T_0: "
               "one cosine per epoch, so that restarts happen at every budget (T_mult = 1, PyTorch's default)"),
    PresetItem("train.epochs=10", _ALL, SILENT, "the paper gives no epoch count; 10, the package default"),
)
"""``--preset paper``. CS-LSTM keeps its authors' own objective (5 MSE epochs, then NLL with
cross-entropy maneuvers): the preset gives it the same recipe and no anchor, not HLTP++'s loss."""

PRESETS: dict[str, tuple[PresetItem, ...]] = {"paper": PAPER}


def check_preset(name: str | None) -> None:
    if name is not None and name not in PRESETS:
        raise UserError(f"unknown preset {name!r}; known: {', '.join(PRESETS)}")


def preset_items(name: str | None, kind: str) -> tuple[PresetItem, ...]:
    """The items of preset ``name`` that apply to ``kind`` (none for ``None``)."""
    check_preset(name)
    return () if name is None else tuple(p for p in PRESETS[name] if kind in p.kinds)


def preset_overrides(name: str | None, kind: str) -> tuple[str, ...]:
    """The ``--set`` items of preset ``name`` for ``kind``."""
    return tuple(p.item for p in preset_items(name, kind))


def pinned_keys(name: str | None, kind: str) -> set[str]:
    """The dotted keys (``train.batch_size``) that preset ``name`` sets for ``kind``."""
    return {p.item.split("=", 1)[0] for p in preset_items(name, kind)}


def describe(name: str | None, kind: str) -> list[str]:
    """One TOML comment line per item: the value and where it comes from."""
    return [f"# {p.item}  [{p.basis}] {p.source}" for p in preset_items(name, kind)]
