"""Every numeric setting of every command's config, fuzzed: 0, -1, NaN, a huge value, a wrong type.

Each value either resolves (and the run it configures starts cleanly: a handful of real
runs below) or is refused in one line naming the key, the value and the range: exit 2,
no traceback. The values are tried where the commands resolve them (``hltp config show``
for ``hltp train``'s tables, :func:`hltp.config.resolve` for ``prepare`` and ``simulate``),
so nothing trains or simulates; the ranges themselves are the fields' annotations.
"""

from __future__ import annotations

import dataclasses
import math
import types
import typing

import pytest

import tiny_registry
from hltp import cli
from hltp.config import check_ranges, field_range, resolve
from hltp.data.prepare import PrepareConfig
from hltp.data.simulate.config import SimulationConfig
from hltp.errors import UserError
from hltp.models.registry import MODEL_KINDS, build_model, default_config
from hltp.training.registry import default_objective_config
from hltp.training.run_config import TrainConfig, resolve_run
from hltp.training.runs import DEFAULT_REGISTRY, TrainRequest, train
from single_thread import one_thread  # noqa: F401 (autouse fixture)

HUGE_INT, HUGE_FLOAT = "1" + "0" * 30, "1e308"
FUZZ = ("0", "-1", "nan", "huge", "abc")


def _numeric(tp) -> int | None:
    """How many numbers a field of annotation ``tp`` holds (1, a tuple's length), or None."""
    tp = typing.get_args(tp)[0] if typing.get_origin(tp) is typing.Annotated else tp
    if typing.get_origin(tp) in (typing.Union, types.UnionType):
        return _numeric(next(a for a in typing.get_args(tp) if a is not type(None)))
    if tp in (int, float):
        return 1
    args = typing.get_args(tp)
    if typing.get_origin(tp) is tuple and args and all(a in (int, float, Ellipsis) for a in args):
        return 4 if args[-1] is Ellipsis else len(args)
    return None


def numeric_keys(cfg, prefix: str = "") -> dict[str, tuple[type, int]]:
    """Dotted key -> (item type, items) of every numeric field of dataclass ``cfg``, nested ones too."""
    hints = typing.get_type_hints(type(cfg))
    out = {}
    for f in dataclasses.fields(cfg):
        value = getattr(cfg, f.name)
        if dataclasses.is_dataclass(value):
            out |= numeric_keys(value, f"{prefix}{f.name}.")
        elif (n := _numeric(hints[f.name])) is not None:
            item = float if "float" in str(hints[f.name]) else int
            out[prefix + f.name] = (item, n)
    return out


def spelled(fuzz: str, item: type, n: int) -> str:
    one = {"huge": HUGE_INT if item is int else HUGE_FLOAT}.get(fuzz, fuzz)
    return one if n == 1 else "[" + ", ".join([one] * n) + "]"  # the TOML spelling config show prints


TRAIN = [(kind, f"{section}.{key}", item, n)
         for kind in MODEL_KINDS
         for section, cfg in (("train", TrainConfig()), ("model", default_config(kind)),
                              ("objective", default_objective_config(kind)))
         for key, (item, n) in numeric_keys(cfg).items()]


def test_the_fuzzed_keys_cover_every_table_and_the_issue_rows():
    keys = {key for _, key, _, _ in TRAIN}
    assert {"train.batch_size", "train.weight_decay", "model.hidden", "train.lr", "train.epochs",
            "train.grad_clip", "objective.kdm.log_var_bounds", "train.max_train_samples",
            "model.decoder.hidden", "model.neuron_config.threshold", "model.itransformer.dropout"} <= keys
    assert {"samples.hist_steps", "maneuvers.brake_ratio", "pooling.ramp_deg", "splits.percent",
            "read.max_speed_mps"} <= set(numeric_keys(PrepareConfig()))
    assert {"minutes", "lanes", "lane_change_s",
            "drivers.truck_fraction"} <= set(numeric_keys(SimulationConfig()))


def test_every_train_setting_resolves_or_is_one_line(capsys):
    parser = cli.build_parser()  # cli.main's parser, built once for the ~500 calls
    refused = 0
    for kind, key, item, n in TRAIN:
        for fuzz in FUZZ:
            value = spelled(fuzz, item, n)
            capsys.readouterr()
            args = parser.parse_args(["config", "show", kind, "--set", f"{key}={value}"])
            code = cli.run_command(args.func, args, "hltp")  # what cli.main returns
            err = capsys.readouterr().err
            assert code in (0, 2), (kind, key, value)
            if code == 2:
                refused += 1
                assert err.count("\n") == 1 and err.startswith("hltp: error: config "), err
                assert key.rsplit(".", 1)[0] in err, err
            else:
                assert err == "", err
            # NaN, a wrong type and a 31-digit integer are refused by every numeric key
            always_refused = fuzz in ("nan", "abc") or (fuzz == "huge" and item is int)
            assert code == 2 or not always_refused, (key, value)
    assert refused > 2 * len(TRAIN)


@pytest.mark.parametrize("default, name", [(PrepareConfig(), "prepare"), (SimulationConfig(), "simulate")])
def test_every_prepare_and_simulate_setting_resolves_or_is_one_line(default, name):
    for key, (item, n) in numeric_keys(default).items():
        for fuzz in FUZZ:
            value = spelled(fuzz, item, n)
            try:
                resolve(default, overrides=[f"{key}={value}"])
            except UserError as e:
                assert "\n" not in str(e), (key, value, str(e))
            else:
                assert fuzz not in ("nan", "abc"), (name, key, value)


@pytest.mark.parametrize("setting, message", [
    ("train.batch_size=0", "config train.batch_size = 0: must be >= 1"),
    ("train.weight_decay=-1", "config train.weight_decay = -1.0: must be >= 0"),
    ("model.hidden=-3", "config model.hidden = -3: must be >= 1"),
    ("train.lr=-1", "config train.lr = -1.0: must be > 0"),
    ("train.epochs=-1", "config train.epochs = -1: must be >= 1"),
    ("train.grad_clip=nan", "config train.grad_clip = nan: must be a finite number"),
    ("objective.kdm.log_var_bounds=1.0,-1.0",
     "config objective.kdm.log_var_bounds = [1.0, -1.0]: must be ascending (low < high)"),
    ("train.max_train_samples=-5", "config train.max_train_samples = -5: must be >= 0"),
    ("model.decoder.hidden=0", "config model.decoder.hidden = 0: must be >= 1"),
    ("model.neuron_config.threshold=-1", "config model.neuron_config: threshold U0 must be positive"),
])
def test_every_row_of_the_issue_is_one_line_from_hltp_train(setting, message, tmp_path, capsys):
    out = tmp_path / "run"
    argv = ["train", "student", "--data", str(tmp_path / "no-data"), "--out", str(out), "--no-teacher",
            "--set", setting]
    assert cli.main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and message in err, err
    assert not out.exists()  # refused before the data is read or anything written


@pytest.mark.parametrize("spelling", ["[-3.0,3.0]", "[-3.0, 3.0]", "-3.0,3.0"])
def test_a_list_setting_takes_the_toml_spelling_config_show_prints(spelling, capsys):
    assert cli.main(["config", "show", "student", "--set", f"objective.kdm.log_var_bounds={spelling}"]) == 0
    assert "log_var_bounds = [-3.0, 3.0]" in capsys.readouterr().out


def test_every_default_is_inside_its_range():
    for cfg in (TrainConfig(), PrepareConfig(), SimulationConfig(),
                *(c for k in MODEL_KINDS for c in (default_config(k), default_objective_config(k)))):
        stack = [cfg]
        while stack:
            c = stack.pop()
            check_ranges(c)
            stack += [v for v in vars(c).values() if dataclasses.is_dataclass(v)]


def test_a_field_without_a_range_is_still_finite():
    assert field_range(float).problem(math.inf) == "must be a finite number"
    assert field_range(int | None).problem(2**63) == "must fit in 64 bits"
    assert field_range(float).problem(-1e300) is None


@pytest.mark.parametrize("settings", [
    ["train.max_train_samples=0", "train.grad_clip=0", "train.weight_decay=0", "model.decoder.basis=0"],
    ["train.lr=1e-300", "train.lr_min=0", "train.restart_epochs=1", "train.checkpoint_every_steps=1"],
    ["model.itransformer.dropout=1.0", "model.spatial.dropout=0", "objective.kdm.log_var_bounds=[-1e-3, 1e-3]"],
])
def test_edge_values_inside_the_ranges_train_cleanly(settings, tmp_path):
    kind = "teacher" if any("itransformer" in s for s in settings) else "student"
    small = {"teacher": ["model.temporal.embed=8", "model.temporal.hidden=8", "model.spatial.channels=8",
                         "model.itransformer.d_model=8", "model.itransformer.ff=8", "model.decoder.hidden=8"],
             "student": ["model.hidden=8", "model.encoding=8", "model.decoder.hidden=8"]}[kind]
    history = train(TrainRequest(kind=kind, data="memory", out=str(tmp_path / "run"), epochs=1, batch_size=16,
                                 alone=kind == "student",
                                 overrides=[*small, *settings, "train.progress=false"]),
                    data=tiny_registry.MemoryData(n_train=32, n_val=16, n_test=16))
    assert len(history) == 1 and math.isfinite(history[0]["train_loss"])


@pytest.mark.parametrize("setting, message", [
    ("model.temporal.heads=3",
     "config model.temporal: heads = 3 must divide hidden = 128 (multi-head attention)"),
    ("model.itransformer.heads=3",
     "config model.itransformer: heads = 3 must divide d_model = 64 (multi-head attention)"),
    ("model.hist_steps=3", "config model.hist_steps = 3: must be >= 4"),
])
def test_settings_that_disagree_are_one_line_from_config_show(setting, message, capsys):
    assert cli.main(["config", "show", "teacher", "--set", setting]) == 2
    assert capsys.readouterr().err == f"hltp: error: {message}\n"


def test_a_model_its_settings_cannot_build_is_one_line():
    _, model_cfg, _ = resolve_run(DEFAULT_REGISTRY, "teacher", None, ["model.decoder.basis=3"])
    with pytest.raises(UserError,
                       match="^config model: decoder basis is a oneshot setting; kind 'lstm' takes basis = 0$"):
        build_model("teacher", model_cfg)
