"""Assertions that model tests share, on batches of :func:`hltp.data.synthetic.synthetic_batch`."""

from __future__ import annotations

import torch

from hltp.data.batch import TrajBatch
from hltp.data.synthetic import synthetic_batch


def assert_valid_prediction(pred, batch_size: int, modes: int, fut_steps: int = 25,
                            n_lat: int | None = 3, n_lon: int | None = 2) -> None:
    """Shapes, sigma > 0, |rho| < 1, probabilities summing to 1 (1e-6), no NaN."""
    assert pred.traj.shape == (batch_size, modes, fut_steps, 5)
    assert torch.isfinite(pred.traj).all()
    assert (pred.traj[..., 2:4] > 0).all()
    assert (pred.traj[..., 4].abs() < 1).all()
    if n_lat is None:
        assert pred.lat_prob is None and pred.lon_prob is None
        return
    assert pred.lat_prob.shape == (batch_size, n_lat) and pred.lon_prob.shape == (batch_size, n_lon)
    for prob in (pred.lat_prob, pred.lon_prob, pred.mode_prob):
        assert (prob >= 0).all()
        torch.testing.assert_close(prob.sum(1), torch.ones(batch_size), atol=1e-6, rtol=0)


def random_objective(pred, seed: int = 0) -> torch.Tensor:
    """A scalar that depends on every output with random weights.

    Random weights matter: the plain sum of a softmax is constant and would
    give its head a zero gradient.
    """
    g = torch.Generator().manual_seed(seed)
    total = (pred.traj * torch.randn(pred.traj.shape, generator=g)).sum()
    for prob in (pred.lat_prob, pred.lon_prob):
        if prob is not None:
            total = total + (prob * torch.randn(prob.shape, generator=g)).sum()
    for value in pred.aux.values():
        total = total + value
    return total


def assert_every_parameter_learns(model: torch.nn.Module, batch: TrajBatch) -> None:
    """Every parameter gets a non-zero gradient and one Adam step changes it."""
    model.train()
    loss = random_objective(model(batch))
    loss.backward()
    silent = [n for n, p in model.named_parameters() if p.grad is None or not p.grad.abs().sum() > 0]
    assert not silent, f"no gradient reaches {silent}"
    before = {n: p.detach().clone() for n, p in model.named_parameters()}
    torch.optim.Adam(model.parameters(), lr=1e-3).step()
    unchanged = [n for n, p in model.named_parameters() if torch.equal(p, before[n])]
    assert not unchanged, f"Adam step left {unchanged} unchanged"


def with_absent_agents_scrambled(batch: TrajBatch, seed: int = 1) -> TrajBatch:
    """The batch with random, large features for every absent agent."""
    g = torch.Generator().manual_seed(seed)
    absent = ~batch.agent_mask[:, :, None, None]  # (B, A, 1, 1)

    def scramble(t: torch.Tensor) -> torch.Tensor:
        noise = 50 * torch.randn(t.shape, generator=g)
        return torch.where(absent if t.dim() == 4 else absent[..., 0], noise, t)

    return TrajBatch(**{**batch.__dict__, "visual": scramble(batch.visual),
                        "visual_weight": scramble(batch.visual_weight),
                        "context": scramble(batch.context)})


def assert_forward_maneuver_is_gt_mode(model: torch.nn.Module, n_lon: int, multimodal: bool) -> None:
    """``model.forward_maneuver`` decodes exactly the ground-truth maneuver's mode of ``forward``."""
    batch = synthetic_batch(6, n_lon=n_lon, seed=4)
    with torch.no_grad():
        full, one = model(batch), model.forward_maneuver(batch, batch.lat, batch.lon)
    mode = batch.lon * 3 + batch.lat if multimodal else torch.zeros_like(batch.lat)
    assert one.traj.shape == (6, 1, 25, 5)
    # The same mode decoded in a batch of a different size: float32 GEMMs block differently by
    # size and CPU (AVX2 differs from AVX-512 here), so equal up to a few units in the last place.
    torch.testing.assert_close(one.traj[:, 0], full.traj[torch.arange(6), mode], atol=1e-6, rtol=1e-6)
    for a, b in ((one.lat_prob, full.lat_prob), (one.lon_prob, full.lon_prob)):
        assert (a is None) == (b is None)
        if a is not None:
            torch.testing.assert_close(a, b, atol=0, rtol=0)
    assert one.aux.keys() == full.aux.keys()
    for key in full.aux:
        torch.testing.assert_close(one.aux[key], full.aux[key], atol=1e-7, rtol=0)


def assert_batched_equals_each_alone(model: torch.nn.Module, batch: TrajBatch) -> None:
    """Each sample's prediction in ``batch`` equals its prediction in a batch of one."""
    with torch.no_grad():
        both = model(batch)
        for s in range(len(batch)):
            alone = model(batch.index(slice(s, s + 1)))
            torch.testing.assert_close(both.traj[s:s + 1], alone.traj, atol=1e-6, rtol=1e-6)
            torch.testing.assert_close(both.lat_prob[s:s + 1], alone.lat_prob, atol=1e-6, rtol=0)
            torch.testing.assert_close(both.lon_prob[s:s + 1], alone.lon_prob, atol=1e-6, rtol=0)


def assert_valid_variant_prediction(pred, batch_size: int, changes: dict) -> None:
    """:func:`assert_valid_prediction` for a model built with config ``changes`` (n_lon, multimodal)."""
    multimodal = changes.get("multimodal", True)
    n_lon = changes.get("n_lon", 2)
    assert_valid_prediction(pred, batch_size, 3 * n_lon if multimodal else 1,
                            n_lat=3 if multimodal else None, n_lon=n_lon)
