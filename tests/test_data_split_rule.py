"""--splits cuts by vehicle share by default; --split-rule max-id is CS-LSTM's rule; the
cache key tells them apart."""

from __future__ import annotations

import numpy as np

from hltp.cli.prepare import build_config
from hltp.data.cache import cache_key
from hltp.data.prepare import run_config
from hltp.data.splits import SplitConfig, assign_splits


def _parse(argv):
    import argparse

    from hltp.cli import prepare

    parser = argparse.ArgumentParser()
    prepare.register(parser.add_subparsers())
    return parser.parse_args(["prepare", "--format", "ngsim", "--input", "x", "--out", "y", *argv])


def test_share_rule_gives_the_percentages_of_vehicles_where_max_id_does_not():
    # Ids as in an excerpt: a dense block and a few late, high ids.
    ids = np.concatenate([np.arange(1, 91), np.arange(1000, 1010)])   # 100 vehicles
    rec = np.zeros(len(ids), np.int32)
    share = np.bincount(assign_splits(rec, ids, SplitConfig()), minlength=3)
    max_id = np.bincount(assign_splits(rec, ids, SplitConfig(rule="max-id")), minlength=3)
    assert share.tolist() == [70, 10, 20]
    assert max_id.tolist() == [90, 0, 10]  # ids <= 707 train, <= 808 validate


def test_the_rule_is_a_flag_and_part_of_the_cache_key():
    default, max_id = build_config(_parse([])), build_config(_parse(["--split-rule", "max-id"]))
    assert default.splits.rule == "share" and max_id.splits.rule == "max-id"
    inputs = [{"sha256": "0" * 64}]
    assert cache_key(inputs, run_config("ngsim", default)) != cache_key(inputs, run_config("ngsim", max_id))
