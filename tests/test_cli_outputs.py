"""Every command: an ``--out`` or ``--json`` that cannot be created is one line and exit 2, before any work."""

from __future__ import annotations

import argparse
from pathlib import Path

import pytest

from hltp import cli
from hltp.errors import UserError
from hltp_export import cli as export_cli


def _commands(parser: argparse.ArgumentParser, prefix: tuple[str, ...] = ()):
    """(argv prefix, sub-parser) of every leaf command, required arguments filled with dummies."""
    subs = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    if not subs:
        yield prefix, parser
        return
    for name, sub in subs[0].choices.items():
        yield from _commands(sub, (*prefix, name))


def _argv(parser: argparse.ArgumentParser, flag: str, path: str) -> list[str]:
    argv = []
    for a in parser._actions:
        if a.option_strings and a.required and flag not in a.option_strings:
            argv += [a.option_strings[0], str(a.choices[0]) if a.choices else "no-such-input"]
        elif not a.option_strings and not isinstance(a, argparse._SubParsersAction) and a.dest != "help":
            argv.append(str(list(a.choices)[0]) if a.choices else "no-such-input")
    return argv + [flag, path]


CASES = [(main, tool, prefix, flag, sub)
         for main, tool, parser in ((cli.main, "hltp", cli.build_parser()),
                                    (export_cli.main, "hltp-export", export_cli.build_parser()))
         for prefix, sub in _commands(parser)
         for flag in ("--out", "--json") if flag in sub._option_string_actions]


def test_the_commands_with_outputs_are_all_found():
    found = {f"{tool} {' '.join(prefix)} {flag}" for _, tool, prefix, flag, _ in CASES}
    # A new command with an output is covered without being listed here.
    assert {"hltp bench --json", "hltp checkpoint convert --out", "hltp demo --out", "hltp energy --json",
            "hltp eval --json", "hltp experiment --out", "hltp plot --out", "hltp predict --out",
            "hltp prepare --out", "hltp simulate --out", "hltp train --out", "hltp-export nir --out",
            "hltp-export onnx --json", "hltp-export onnx --out"} <= found
    folders = {" ".join(prefix) for _, tool, prefix, flag, sub in CASES
               if flag == "--out" and sub.get_default("out_is_folder")}
    assert folders == {"train", "plot", "simulate", "demo", "experiment", "prepare"}


@pytest.mark.parametrize("main, tool, prefix, flag, sub", CASES,
                         ids=[f"{c[1]} {' '.join(c[2])} {c[3]}" for c in CASES])
def test_an_output_below_a_file_is_one_line(main, tool, prefix, flag, sub, tmp_path, capsys):
    blocker = tmp_path / "a-file"
    blocker.write_text("")
    target = blocker / "sub" / "out.json"
    assert main([*prefix, *_argv(sub, flag, str(target))]) == 2
    err = capsys.readouterr().err
    assert err == f"{tool}: error: {target}: {flag} cannot be created: {blocker} is a file, not a folder\n"


@pytest.mark.parametrize("command", ["train", "plot", "simulate", "demo", "experiment", "prepare"])
def test_a_folder_output_that_is_a_file_is_one_line(command, tmp_path, capsys):
    parser = dict(_commands(cli.build_parser()))[(command,)]
    blocker = tmp_path / "a-file"
    blocker.write_text("")
    assert cli.main([command, *_argv(parser, "--out", str(blocker))]) == 2
    expected = f"hltp: error: {blocker}: --out cannot be created: it is a file, not a folder\n"
    assert capsys.readouterr().err == expected
    assert blocker.read_text() == ""


def test_an_out_in_a_folder_that_refuses_files_is_one_line_even_for_root(tmp_path, capsys):
    # /proc accepts os.access(W_OK) for root but no new file: the check must try, not ask.
    from hltp.io import check_output_path

    if not Path("/proc/self").is_dir():
        pytest.skip("no /proc here")
    with pytest.raises(UserError, match="/proc/nope: --out cannot be created: /proc is not writable"):
        check_output_path("/proc/nope")
    check_output_path(tmp_path / "new" / "run")  # a writable place passes and leaves nothing behind
    assert list(tmp_path.iterdir()) == []
