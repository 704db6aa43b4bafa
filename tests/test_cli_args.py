"""The shared options of hltp.cli.args: one name, one default and one meaning in every command."""

from __future__ import annotations

import argparse

import pytest

from hltp.cli import build_parser
from hltp.cli.args import MODEL_KINDS, add_threads_argument
from hltp.models.registry import MODEL_KINDS as REGISTRY_KINDS
from hltp_export.cli import build_parser as export_parser


def _commands(parser: argparse.ArgumentParser, prefix: str = ""):
    """(name, parser) of every leaf command under ``parser`` (``config show``, ``onnx``, ...)."""
    subs = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    if not subs:
        yield prefix.strip(), parser
        return
    for name, child in subs[0].choices.items():
        yield from _commands(child, f"{prefix} {name}")


COMMANDS = dict(_commands(build_parser())) | {f"export {k}": v for k, v in _commands(export_parser())}


def _option(parser: argparse.ArgumentParser, flag: str):
    return next((a for a in parser._actions if flag in a.option_strings), None)


def test_the_kinds_spelt_out_for_help_are_the_registry_kinds():
    assert MODEL_KINDS == REGISTRY_KINDS


def test_every_command_was_found():
    assert len(COMMANDS) == 15 and {"config show", "checkpoint convert", "export onnx", "export nir"} <= set(COMMANDS)


@pytest.mark.parametrize("flag, declared_by", [
    ("--device", {"eval", "experiment", "predict", "train"}),
    ("--threads", {"simulate", "prepare", "train", "eval", "demo", "experiment", "plot", "predict", "bench",
                   "energy", "export onnx", "export nir"}),
    ("--set", {"simulate", "prepare", "train", "config show"}),
    ("--config", {"simulate", "prepare", "train", "experiment", "params", "config show"}),
    ("--json", {"eval", "bench", "energy", "export onnx"}),
])
def test_a_shared_option_has_one_default_and_one_destination(flag, declared_by):
    found = {name: _option(p, flag) for name, p in COMMANDS.items() if _option(p, flag) is not None}
    assert set(found) == declared_by
    assert len({(a.dest, a.default if not isinstance(a.default, list) else tuple(a.default),
                 tuple(a.choices or ()), a.metavar if flag != "--set" else None, a.help if flag == "--device" else None)
                for a in found.values()}) == 1


def test_device_defaults_to_none_everywhere_and_parses_cuda():
    for name in ("eval", "experiment", "predict", "train"):
        assert _option(COMMANDS[name], "--device").default is None
    args = build_parser().parse_args(["eval", "--baseline", "cv", "--data", "d", "--device", "cuda"])
    assert args.device == "cuda"


def test_set_collects_into_overrides_for_every_command_that_has_it():
    parser = build_parser()
    args = parser.parse_args(["simulate", "--out", "o", "--set", "a=1", "--set", "b=2"])
    assert args.overrides == ["a=1", "b=2"]
    assert parser.parse_args(["prepare", "--format", "csv", "--input", "i", "--out", "o"]).overrides == []


def test_progress_defaults_stay_per_command():
    # demo, eval, predict, prepare, simulate show bars; experiment does not; train leaves it to the config.
    defaults = {name: _option(p, "--progress").default for name, p in COMMANDS.items() if _option(p, "--progress")}
    assert defaults == {"demo": True, "eval": True, "predict": True, "prepare": True, "simulate": True,
                        "experiment": False, "train": None}


@pytest.mark.parametrize("text, expected", [("3", 3), ("1", 1)])
def test_threads_takes_a_positive_whole_number(text, expected):
    p = argparse.ArgumentParser()
    add_threads_argument(p)
    assert p.parse_args(["--threads", text]).threads == expected
    assert p.parse_args([]).threads is None


@pytest.mark.parametrize("text", ["0", "-2", "two"])
def test_threads_refuses_what_is_not_a_positive_whole_number(text, capsys):
    p = argparse.ArgumentParser()
    add_threads_argument(p)
    with pytest.raises(SystemExit):
        p.parse_args(["--threads", text])
    assert "--threads" in capsys.readouterr().err


def test_out_says_whether_it_is_a_folder_for_every_command_that_writes_one():
    parser, exporter = build_parser(), export_parser()
    folders = {name: parser.parse_args(argv).out_is_folder for name, argv in {
        "simulate": ["simulate", "--out", "o"], "prepare": ["prepare", "--format", "csv", "--input", "i", "--out", "o"],
        "train": ["train", "teacher", "--data", "d", "--out", "o"], "demo": ["demo"],
        "experiment": ["experiment", "comparison", "--data", "d", "--out", "o"],
        "plot": ["plot", "r", "--data", "d", "--out", "o"],
        "predict": ["predict", "r", "--data", "d", "--out", "o.csv"],
        "checkpoint": ["checkpoint", "convert", "r"]}.items()}
    folders |= {name: exporter.parse_args([name, "r", "--out", "o"]).out_is_folder for name in ("onnx", "nir")}
    assert folders == {"simulate": True, "prepare": True, "train": True, "demo": True, "experiment": True,
                       "plot": True, "predict": False, "checkpoint": False, "onnx": False, "nir": False}
    assert parser.parse_args(["demo"]).out == "demo"
    outs = {name for name, p in COMMANDS.items() if _option(p, "--out")}
    assert outs == {"simulate", "prepare", "train", "demo", "experiment", "plot", "predict", "checkpoint convert",
                    "export onnx", "export nir"}
