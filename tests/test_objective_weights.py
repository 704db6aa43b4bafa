"""The learned loss weights logged each epoch are picked by the attribute that holds them,
never by size: an objective's other small parameters stay out of metrics.csv."""

from __future__ import annotations

import torch
from torch import nn

from hltp.training.trainer import objective_weights


class Objective(nn.Module):
    def __init__(self, log_var: nn.Parameter | None):
        super().__init__()
        self.model = nn.Linear(2, 1)                  # 3 parameters of the model: not logged
        self.temperature = nn.Parameter(torch.ones(()))  # small, but not a loss weight
        if log_var is None:
            self.register_parameter("log_var", None)
        else:
            self.log_var = log_var


def test_the_four_kdm_log_variances_are_logged_in_order():
    weights = objective_weights(Objective(nn.Parameter(torch.tensor([0.5, -1.0, 2.0, 0.25]))))
    assert weights == {"param_log_var_0": 0.5, "param_log_var_1": -1.0, "param_log_var_2": 2.0,
                       "param_log_var_3": 0.25}


def test_a_scalar_log_variance_has_no_index():
    assert objective_weights(Objective(nn.Parameter(torch.tensor(-0.75)))) == {"param_log_var": -0.75}


def test_fixed_weights_log_nothing():
    # KDMDistiller with kdm.learned = false registers log_var as None.
    assert objective_weights(Objective(None)) == {}


def test_the_kdm_distiller_holds_its_weights_where_they_are_looked_up():
    from hltp.training.distill import KDMConfig, KDMDistiller
    from hltp.training.objectives import LossConfig

    student, teacher = nn.Linear(1, 1), nn.Linear(1, 1)
    kdm = KDMDistiller(student, teacher, KDMConfig(init_log_var=(0.0, 1.0, 2.0, 3.0)), LossConfig())
    assert objective_weights(kdm) == {f"param_log_var_{i}": float(i) for i in range(4)}
