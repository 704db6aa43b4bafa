"""Scene tensors on hand-made cases: speed bands, the visual sector, headings, accelerations."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hltp.data.scene import (VisualPoolingConfig, fill_acceleration, headings, neighbour_features,
                             speed_band, target_features, visual_weights, wrap_angle)
from hltp.errors import UserError

KMH = 1 / 3.6


def _at(bearing_deg: float, dist: float = 20.0) -> np.ndarray:
    """Offset (dx, dy) at ``bearing_deg`` from straight ahead (+ toward +x)."""
    b = math.radians(bearing_deg)
    return np.array([[dist * math.sin(b), dist * math.cos(b)]])   # (T=1, 2)


def test_speed_bands_use_the_paper_thresholds():
    v = np.array([0.0, 29.99, 30.0, 59.9, 60.0, 89.9, 90.0, 200.0]) * KMH
    assert speed_band(v, VisualPoolingConfig()).tolist() == [0, 0, 1, 1, 2, 2, 3, 3]
    custom = VisualPoolingConfig(speed_thresholds_kmh=(0, 50), central_half_angle_deg=(40, 20),
                                 peripheral_weight=(0.5, 0.2))
    assert speed_band(np.array([49.0, 51.0]) * KMH, custom).tolist() == [0, 1]


@pytest.mark.parametrize("speed_kmh, bearing, want", [
    (100, 0.0, 1.0),            # straight ahead: central
    (100, 19.9, 1.0),           # inside the 20 deg half-angle of band 3
    (100, 27.5, 0.7),           # halfway down the 15 deg ramp: 0.4 + 0.6 * 0.5
    (100, -27.5, 0.7),          # symmetric left / right
    (100, 35.0, 0.4),           # beyond the ramp: band 3's peripheral weight
    (100, 180.0, 0.4),          # behind (mirror)
    (20, 55.0, 1.0),            # the same agent is central at low speed (60 deg field) ...
    (20, 90.0, 0.7),            # ... and peripheral alongside
    (45, 52.5, 0.8),            # band 1: 0.6 + 0.4 * (1 - 7.5/15)
    (75, 30.0, 1.0),            # band 2 edge
])
def test_visual_weights_on_known_bearings(speed_kmh, bearing, want):
    w = visual_weights(_at(bearing), np.zeros(1), np.array([speed_kmh * KMH]), VisualPoolingConfig())
    assert w.shape == (1,) and w[0] == pytest.approx(want, abs=1e-5)


def test_visual_sector_follows_the_target_heading():
    cfg = VisualPoolingConfig()
    ahead_left = _at(-40.0)
    heading = np.array([math.radians(-40.0)])                     # turning left toward it
    assert visual_weights(ahead_left, heading, np.array([30.0]), cfg)[0] == pytest.approx(1.0)
    assert visual_weights(ahead_left, np.zeros(1), np.array([30.0]), cfg)[0] == pytest.approx(0.4)


def test_narrower_field_at_higher_speed_never_raises_a_weight():
    cfg = VisualPoolingConfig()
    bearings = np.linspace(-180, 180, 73)
    rel = np.stack([20 * np.sin(np.radians(bearings)), 20 * np.cos(np.radians(bearings))], -1)
    by_band = [visual_weights(rel, np.zeros(73), np.full(73, v * KMH), cfg) for v in (10, 40, 70, 110)]
    for slow, fast in zip(by_band, by_band[1:]):
        assert (fast <= slow + 1e-6).all() and (fast < slow).any()


@pytest.mark.parametrize("kwargs", [
    {"speed_thresholds_kmh": (10.0, 30.0, 60.0, 90.0)},
    {"speed_thresholds_kmh": (0.0, 60.0, 30.0, 90.0)},
    {"central_half_angle_deg": (60.0, 45.0, 30.0)},
    {"peripheral_weight": (0.7, 0.6, 0.5, 1.5)},
    {"ramp_deg": -1.0},
])
def test_bad_pooling_config_is_a_user_error(kwargs):
    with pytest.raises(UserError):
        VisualPoolingConfig(**kwargs)


def test_headings_from_position_increments():
    n = 6
    x = np.array([0.0, 0.1, 0.2, 0.3, 0.3, 0.3])                # drifts right, then straight
    y = np.array([0.0, 0.1, 0.2, 0.3, 0.4, 0.4])                # stops at the last row
    start, end = np.zeros(n, np.int64), np.full(n, n)
    h = headings(x, y, start, end, step=2)
    # rows 0, 1: forward over 2 rows (45 deg); rows 2, 3: back 2 rows (45 deg);
    # row 4: (0.1, 0.2) back -> atan2(0.1, 0.2); row 5: moved (0, 0.1) -> 0.
    want = [math.pi / 4] * 4 + [math.atan2(0.1, 0.2), 0.0]
    np.testing.assert_allclose(h, want, atol=1e-12)
    assert headings(np.zeros(3), np.array([0, 0.01, 0.02]), np.zeros(3, np.int64), np.full(3, 3), 2).tolist() == [0, 0, 0]


def test_fill_acceleration_keeps_known_and_differences_unknown():
    v = np.array([10.0, 11.0, 13.0, 13.0, 5.0])
    a = np.array([np.nan, np.nan, 7.0, np.nan, np.nan])
    start = np.array([0, 0, 0, 0, 4])
    end = np.array([4, 4, 4, 4, 5])                               # rows 0-3 one segment, 4 alone
    got = fill_acceleration(v, a, start, end, 0.1)
    np.testing.assert_allclose(got, [10.0, 10.0, 7.0, 0.0, 0.0])


def test_derived_acceleration_never_reads_a_later_row():
    rng = np.random.default_rng(0)
    v = 20 + rng.normal(size=12)
    a = np.full(12, np.nan)
    start, end = np.zeros(12, np.int64), np.full(12, 12)
    base = fill_acceleration(v, a, start, end, 0.1)
    for t in range(1, 11):  # change the speed after row t: rows 1..t must not move
        later = v.copy()
        later[t + 1:] += 5.0
        np.testing.assert_array_equal(fill_acceleration(later, a, start, end, 0.1)[1:t + 1], base[1:t + 1])


def test_feature_layouts_and_heading_wrap():
    pos = np.array([[[0.0, -1.0], [0.0, 0.0]]])                    # (B=1, T=2, 2)
    s, m = target_features(pos, np.array([[10.0, 11.0]]), np.array([[0.5, 0.6]]), np.array([[0.1, 0.2]]))
    assert s.tolist() == [[[0.0, -1.0, 10.0, 0.5], [0.0, 0.0, 11.0, 0.6]]]
    assert m.tolist() == [[[10.0, 0.1], [11.0, 0.2]]]
    s_n, m_n, h_n = neighbour_features(np.array([[3.7, 10.0]]), np.array([2.0]), np.array([-1.0]),
                                       np.array([2 * math.pi - 0.1]), np.zeros(1), np.array([25.0]),
                                       VisualPoolingConfig())
    assert s_n.tolist() == [[3.7, 10.0, 2.0, -1.0]]
    assert m_n[0, 1] == pytest.approx(-0.1) and 0 < h_n[0] <= 1
    assert wrap_angle(np.array([math.pi, -math.pi, 3 * math.pi / 2])).tolist() == pytest.approx(
        [-math.pi, -math.pi, -math.pi / 2])
