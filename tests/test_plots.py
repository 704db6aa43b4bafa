"""Figures are written atomically: a failed save keeps the old file and leaves no temporary."""

from __future__ import annotations

import pytest

from hltp.plots.figures import _loss_scale, _pyplot, save_figure


def test_failed_save_keeps_the_old_figure(tmp_path):
    plt = _pyplot()
    out = tmp_path / "curves.png"
    fig, ax = plt.subplots()
    ax.plot([0, 1], [1, 0])
    save_figure(fig, out)
    before = out.read_bytes()
    assert before[:8] == b"\x89PNG\r\n\x1a\n"
    bad = tmp_path / "curves.notaformat"
    bad.write_bytes(b"old")
    fig, _ = plt.subplots()
    with pytest.raises(ValueError):
        save_figure(fig, bad)  # matplotlib refuses the format
    assert bad.read_bytes() == b"old" and out.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["curves.notaformat", "curves.png"]


@pytest.mark.parametrize("values, scale", [([2.1, 1.9, 1.7], "linear"), ([-0.4, 0.2, 0.1], "linear"),
                                           ([881.5, 59.0, 2.4], "symlog")])
def test_loss_axes_go_symlog_only_over_decades(values, scale):
    # A symlog axis over a narrow range shows no tick labels at all (the values become unreadable).
    plt = _pyplot()
    fig, ax = plt.subplots()
    ax.plot([1, 2, 3], values)
    assert _loss_scale(ax) == scale == ax.get_yscale()
    plt.close(fig)
