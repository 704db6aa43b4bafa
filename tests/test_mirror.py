"""Left/right mirroring (``train.mirror``): exact involution, hand-checked fields, resume-exact."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch

from hltp.data.batch import GRID_ROWS, TrajBatch
from hltp.data.mirror import GRID_MIRROR, mirror_batch, mode_mirror, random_mirror
from hltp.data.synthetic import synthetic_batch
from hltp.training.teacher_cache import TaughtBatch


def taught(batch: TrajBatch, seed: int = 3) -> TaughtBatch:
    g = torch.Generator().manual_seed(seed)
    b = len(batch)
    fields = {f.name: getattr(batch, f.name) for f in dataclasses.fields(TrajBatch)}
    return TaughtBatch(**fields, teacher_traj=torch.randn(b, 6, 25, 5, generator=g),
                       teacher_lat=torch.softmax(torch.randn(b, 3, generator=g), 1),
                       teacher_lon=torch.softmax(torch.randn(b, 2, generator=g), 1))


def assert_same(a, b) -> None:
    for f in dataclasses.fields(a):
        assert torch.equal(getattr(a, f.name), getattr(b, f.name)), f.name


def test_mirroring_twice_is_the_identity_on_a_batch():
    batch = taught(synthetic_batch(8, seed=2))
    which = torch.tensor([True, False, True, True, False, True, False, True])
    once = mirror_batch(batch, which)
    assert_same(mirror_batch(once, which), batch)
    assert_same(mirror_batch(mirror_batch(batch)), batch)
    assert not torch.equal(once.hist, batch.hist)
    kept = ~which
    for f in dataclasses.fields(batch):
        assert torch.equal(getattr(once, f.name)[kept], getattr(batch, f.name)[kept]), f.name


def test_mirror_by_hand():
    batch = taught(synthetic_batch(2, seed=4))
    m = mirror_batch(batch)
    torch.testing.assert_close(m.hist, batch.hist * torch.tensor([-1.0, 1.0]), rtol=0, atol=0)
    torch.testing.assert_close(m.fut[..., 1], batch.fut[..., 1], rtol=0, atol=0)
    assert torch.equal(m.lat, torch.tensor([0, 2, 1])[batch.lat])
    left_row3, right_row3 = 0 * GRID_ROWS + 3, 2 * GRID_ROWS + 3
    assert torch.equal(m.nbr_mask[:, left_row3], batch.nbr_mask[:, right_row3])
    torch.testing.assert_close(m.nbr_hist[:, left_row3, :, 0], -batch.nbr_hist[:, right_row3, :, 0])
    # Agents are grid cell + 1: S's lateral offset negated, speed/acceleration kept, H moved.
    torch.testing.assert_close(m.visual[:, 1 + left_row3, :, 0], -batch.visual[:, 1 + right_row3, :, 0])
    torch.testing.assert_close(m.visual[:, 1 + left_row3, :, 2:], batch.visual[:, 1 + right_row3, :, 2:])
    torch.testing.assert_close(m.visual_weight[:, 1 + left_row3], batch.visual_weight[:, 1 + right_row3])
    torch.testing.assert_close(m.context[:, 0, :, 1], -batch.context[:, 0, :, 1])   # heading
    torch.testing.assert_close(m.context[:, 0, :, 0], batch.context[:, 0, :, 0])    # speed
    # Teacher modes m = lon * 3 + lat: mode 1 (normal, left) is mode 2 (normal, right) mirrored.
    assert mode_mirror(6, 3).tolist() == [0, 2, 1, 3, 5, 4]
    torch.testing.assert_close(m.teacher_traj[:, 1, :, 0], -batch.teacher_traj[:, 2, :, 0])
    torch.testing.assert_close(m.teacher_traj[:, 1, :, 4], -batch.teacher_traj[:, 2, :, 4])
    torch.testing.assert_close(m.teacher_traj[:, 1, :, 1:4], batch.teacher_traj[:, 2, :, 1:4])
    torch.testing.assert_close(m.teacher_lat, batch.teacher_lat[:, [0, 2, 1]])
    torch.testing.assert_close(m.teacher_lon, batch.teacher_lon)
    assert sorted(GRID_MIRROR.tolist()) == list(range(39)) and GRID_MIRROR[19] == 19


def test_prepared_sample_mirrors_like_its_mirrored_road(tmp_path):
    """A real-pipeline batch: the mirror of the scene tensors equals the features the
    pipeline computes from the mirrored positions (x -> -x, headings negated)."""
    from hltp.data.scene import neighbour_features, VisualPoolingConfig

    rng = np.random.default_rng(0)
    rel = rng.normal(0, 10, (5, 16, 2))
    dv, da, dh = rng.normal(size=(3, 5, 16))
    h0, v0 = rng.normal(0, 0.05, (5, 16)), rng.uniform(5, 30, (5, 16))
    cfg = VisualPoolingConfig()
    s, m, w = neighbour_features(rel, dv, da, dh, h0, v0, cfg)
    rel_m = rel * np.array([-1.0, 1.0])
    s2, m2, w2 = neighbour_features(rel_m, dv, da, -dh, -h0, v0, cfg)
    np.testing.assert_allclose(s2[..., 0], -s[..., 0])
    np.testing.assert_allclose(m2[..., 1], -m[..., 1], atol=1e-12)
    np.testing.assert_allclose(w2, w, atol=1e-6)  # H moves unchanged, as mirror_batch assumes


def test_random_mirror_depends_only_on_seed_epoch_step():
    batch = synthetic_batch(64, seed=1)
    a, b = random_mirror(batch, 5, 1, 3), random_mirror(batch, 5, 1, 3)
    assert_same(a, b)
    flipped = (a.hist[:, 0, 0] != batch.hist[:, 0, 0]).float().mean()
    assert 0.3 < float(flipped) < 0.7
    assert not torch.equal(random_mirror(batch, 5, 1, 4).hist, a.hist)
    with pytest.raises(AssertionError):
        assert_same(random_mirror(batch, 5, 2, 3), a)
