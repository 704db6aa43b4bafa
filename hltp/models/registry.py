"""One place that knows every model kind: its config class, defaults and model.

``kind`` is one of :data:`MODEL_KINDS`. A checkpoint stores ``kind``,
``hltp.config.to_dict(model_config)`` and ``model.state_dict()``;
:func:`hltp.training.checkpoint.rebuild_model` turns these back into the same model.
Training objectives live above the models, in :mod:`hltp.training.registry`.

>>> from hltp.config import from_dict, to_dict
>>> cfg = default_config("cslstm")
>>> model = build_model("cslstm", cfg)
>>> from_dict(type(cfg), to_dict(cfg)) == cfg
True
"""

from __future__ import annotations

from typing import Any, Mapping

from torch import nn

from hltp.config import from_dict
from hltp.errors import UserError
from hltp.models.cslstm import CSLSTM, CSLSTMConfig
from hltp.models.student import Student, StudentConfig
from hltp.models.teacher import Teacher, TeacherConfig

__all__ = ["MODEL_KINDS", "build_model", "check_kind", "config_class", "default_config"]

MODEL_KINDS = ("teacher", "student", "cslstm")

_MODELS: dict[str, tuple[type, type[nn.Module]]] = {
    "teacher": (TeacherConfig, Teacher),
    "student": (StudentConfig, Student),
    "cslstm": (CSLSTMConfig, CSLSTM),
}


def check_kind(kind: str) -> None:
    """``kind`` is a known model kind, else a :class:`UserError` naming the known ones."""
    if kind not in MODEL_KINDS:
        raise UserError(f"unknown model kind {kind!r}; expected one of {', '.join(MODEL_KINDS)}")


def config_class(kind: str) -> type:
    """The config dataclass of ``kind``."""
    check_kind(kind)
    return _MODELS[kind][0]


def default_config(kind: str) -> Any:
    """The default model config of ``kind`` (the paper's / the published sizes)."""
    return config_class(kind)()


def build_model(kind: str, cfg: Any = None) -> nn.Module:
    """A fresh model of ``kind`` from its config (a dataclass, a plain dict, or None)."""
    check_kind(kind)
    cfg_cls, model_cls = _MODELS[kind]
    if cfg is None:
        cfg = cfg_cls()
    elif isinstance(cfg, Mapping):
        cfg = from_dict(cfg_cls, cfg)
    elif not isinstance(cfg, cfg_cls):
        raise UserError(f"{kind} model: expected a {cfg_cls.__name__}, got {type(cfg).__name__}")
    try:
        return model_cls(cfg)
    except (ValueError, AssertionError) as err:  # settings that disagree (torch asserts some)
        raise UserError(f"config model: {err}") from None
