"""One bivariate-Gaussian density: losses, metrics and plots agree, and stay finite at |rho| = 1."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from scipy.stats import multivariate_normal

from hltp import losses
from hltp.density import bivariate_log_prob
from hltp.metrics import TrajectoryMetrics
from hltp.models.output import Prediction
from hltp.plots.figures import mixture_density


def test_plot_density_is_the_scipy_mixture_summed_over_steps():
    traj = torch.tensor([[[[1.0, 20.0, 0.8, 3.0, 0.3], [0.5, 30.0, 1.2, 4.0, -0.6]]],
                         [[[-2.0, 25.0, 0.5, 2.0, 0.0], [-3.0, 35.0, 0.7, 2.5, 0.9]]]]).transpose(0, 1)
    pred = Prediction(traj, torch.tensor([[0.25, 0.75]]), torch.tensor([[1.0]]))  # (B=1, M=2, T_f=2, 5)
    xs, ys = np.linspace(-5, 5, 7), np.linspace(10, 40, 9)
    got = mixture_density(pred, 0, xs, ys)
    want = np.zeros((len(ys), len(xs)))
    for m, w in enumerate(pred.mode_prob[0].tolist()):
        for t in range(2):
            mx, my, sx, sy, r = traj[0, m, t].tolist()
            cov = [[sx * sx, r * sx * sy], [r * sx * sy, sy * sy]]
            for iy, y in enumerate(ys):
                for ix, x in enumerate(xs):
                    want[iy, ix] += w * multivariate_normal.pdf([x, y], [mx, my], cov)
    np.testing.assert_allclose(got, want, rtol=1e-10, atol=1e-300)


def test_saturated_correlation_gives_the_same_finite_nll_in_metrics_and_loss():
    # CS-LSTM's authors' tanh correlation reaches exactly 1.0 in float32.
    traj = torch.zeros(1, 1, 25, 5)
    traj[..., 2:4] = 1.0
    traj[..., 4] = torch.tanh(torch.tensor(20.0))
    assert traj[0, 0, 0, 4].item() == 1.0
    fut = torch.full((1, 25, 2), 0.5)
    mask = torch.ones(1, 25)
    acc = TrajectoryMetrics()
    acc.update(Prediction(traj, None, None), fut, mask)
    nll = acc.compute()["nll"]
    want = losses.bivariate_nll(traj[:, 0].double(), fut.double(), mask.double()).item()
    assert np.isfinite(nll) and nll == pytest.approx(want, rel=1e-12)


def test_float64_density_matches_scipy_logpdf():
    traj = torch.tensor([0.3, -1.0, 0.7, 2.0, -0.4], dtype=torch.float64)
    y = torch.tensor([1.0, 0.5], dtype=torch.float64)
    cov = [[0.49, -0.4 * 0.7 * 2.0], [-0.4 * 0.7 * 2.0, 4.0]]
    want = multivariate_normal.logpdf([1.0, 0.5], [0.3, -1.0], cov)
    assert bivariate_log_prob(traj, y).item() == pytest.approx(want, rel=1e-12)
