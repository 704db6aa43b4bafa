"""One place that knows every trainable model kind: configs, models, objectives.

``kind`` is one of :data:`MODEL_KINDS`. A checkpoint stores ``kind``,
``hltp.config.to_dict(model_config)`` and ``model.state_dict()``;
:func:`rebuild_model` turns these back into the same model.

Objectives (``build_objective``) return :class:`LossOutput` and own every
learnable parameter of training:

- ``teacher``: ``L_traj + L_man + L_st``.
- ``student``: with a ``teacher`` given, KDM distillation against it
  (:class:`hltp.distill.KDMDistiller`; ``cfg.kdm.learned = False`` for fixed
  equal weights); without one, the plain ``L_traj + L_man`` (the paper's
  ablation F, HLTP++(SM)).
- ``cslstm``: CS-LSTM's schedule: ``cfg.loss.pretrain_epochs`` (default 5)
  epochs of trajectory MSE, then ``L_traj + L_man`` with cross-entropy
  maneuver loss. The trainer must call ``objective.set_epoch(epoch)`` at the
  start of each epoch (every objective has the hook).

Training NLL scores the ground-truth maneuver's mode (``cfg.loss.traj_nll =
"mixture"`` for the mixture NLL); evaluation never uses ground truth.

>>> from hltp.config import from_dict, to_dict
>>> cfg = default_config("cslstm")
>>> model = build_model("cslstm", cfg)
>>> from_dict(type(cfg), to_dict(cfg)) == cfg
True
>>> build_objective("cslstm", model).cfg.pretrain_epochs
5
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Mapping

from torch import nn

from hltp.config import from_dict
from hltp.distill import KDMConfig, KDMDistiller
from hltp.errors import UserError
from hltp.models.cslstm import CSLSTM, CSLSTMConfig
from hltp.models.student import Student, StudentConfig
from hltp.models.teacher import Teacher, TeacherConfig
from hltp.objectives import LossConfig, LossOutput, Objective, SupervisedObjective

__all__ = [
    "MODEL_KINDS", "LossOutput", "ObjectiveConfig", "build_model", "build_objective",
    "config_class", "default_config", "default_objective_config", "rebuild_model",
]

MODEL_KINDS = ("teacher", "student", "cslstm")

_MODELS: dict[str, tuple[type, type[nn.Module]]] = {
    "teacher": (TeacherConfig, Teacher),
    "student": (StudentConfig, Student),
    "cslstm": (CSLSTMConfig, CSLSTM),
}


@dataclass
class ObjectiveConfig:
    loss: LossConfig = field(default_factory=LossConfig)
    kdm: KDMConfig = field(default_factory=KDMConfig)  # student with a teacher only


def _check_kind(kind: str) -> None:
    if kind not in MODEL_KINDS:
        raise UserError(f"unknown model kind {kind!r}; expected one of {', '.join(MODEL_KINDS)}")


def config_class(kind: str) -> type:
    """The config dataclass of ``kind``."""
    _check_kind(kind)
    return _MODELS[kind][0]


def default_config(kind: str) -> Any:
    """The default model config of ``kind`` (the paper's / the published sizes)."""
    return config_class(kind)()


def default_objective_config(kind: str) -> ObjectiveConfig:
    """The default objective config of ``kind`` (CS-LSTM: 5 MSE epochs, cross-entropy)."""
    _check_kind(kind)
    if kind == "cslstm":
        return ObjectiveConfig(loss=LossConfig(maneuver_loss="ce", pretrain_epochs=5))
    return ObjectiveConfig()


def build_model(kind: str, cfg: Any = None) -> nn.Module:
    """A fresh model of ``kind`` from its config (a dataclass, a plain dict, or None)."""
    _check_kind(kind)
    cfg_cls, model_cls = _MODELS[kind]
    if cfg is None:
        cfg = cfg_cls()
    elif isinstance(cfg, Mapping):
        cfg = from_dict(cfg_cls, cfg)
    elif not isinstance(cfg, cfg_cls):
        raise UserError(f"{kind} model: expected a {cfg_cls.__name__}, got {type(cfg).__name__}")
    return model_cls(cfg)


def rebuild_model(kind: str, cfg: Mapping[str, Any], state_dict: Mapping[str, Any]) -> nn.Module:
    """The model stored as ``(kind, to_dict(config), state_dict)``."""
    model = build_model(kind, cfg)
    try:
        model.load_state_dict(state_dict)
    except RuntimeError as e:
        first = str(e).strip().splitlines()[0]
        raise UserError(f"{kind} weights do not fit its config: {first}") from None
    return model


def _maneuvers(model: nn.Module) -> tuple[int, int] | None:
    cfg = getattr(model, "cfg", None)
    if cfg is None or not getattr(cfg, "multimodal", True):
        return None
    return getattr(cfg, "n_lat", None), getattr(cfg, "n_lon", None)


def build_objective(
    kind: str,
    model: nn.Module,
    cfg: ObjectiveConfig | None = None,
    teacher: nn.Module | None = None,
) -> Objective:
    """The training objective of ``kind`` around ``model`` (see the module docstring)."""
    _check_kind(kind)
    if cfg is None:
        cfg = default_objective_config(kind)
    if teacher is None:
        return SupervisedObjective(model, cfg.loss)
    if kind != "student":
        raise UserError(f"a teacher is only used to distill a student, not a {kind}")
    stu, tea = _maneuvers(model), _maneuvers(teacher)
    if stu is not None and tea is not None and stu != tea:
        raise UserError(
            f"student maneuver classes {stu[0]} x {stu[1]} differ from the teacher's "
            f"{tea[0]} x {tea[1]} (lat x lon)"
        )
    return KDMDistiller(model, teacher, cfg.kdm, cfg.loss)
