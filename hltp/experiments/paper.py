"""The paper's published numbers, transcribed exactly, each with the table it comes from.

Liao et al., "Less is More: Efficient Brain-Inspired Learning for Autonomous Driving
Trajectory Prediction". RMSE in metres at 1-5 s and their average ("AVG"); the
paper's own inconsistencies are kept as printed (e.g. HLTP++ on MoCAD averages 1.71
in Table 1 and 1.62 in the complexity table; CS-LSTM on HighD 1.48 and 1.49).

>>> TABLE1["NGSIM"]["HLTP++"]
(0.46, 0.98, 1.52, 2.17, 3.02, 1.63)
>>> ABLATION["F"]["HighD"][-1]
0.52
"""

from __future__ import annotations

DATASETS = ("NGSIM", "HighD", "MoCAD")

TABLE1_SOURCE = "Table 1 (comparison with SOTA baselines)"
# dataset -> model -> (1 s, 2 s, 3 s, 4 s, 5 s, AVG); only the models this repository trains.
TABLE1: dict[str, dict[str, tuple[float, ...]]] = {
    "NGSIM": {"CS-LSTM": (0.61, 1.27, 2.09, 3.10, 4.37, 2.29),
              "HLTP++": (0.46, 0.98, 1.52, 2.17, 3.02, 1.63),
              "HLTP++ (h)": (0.49, 1.05, 1.64, 2.34, 3.27, 1.76)},
    "HighD": {"CS-LSTM": (0.22, 0.61, 1.24, 2.10, 3.27, 1.48),
              "HLTP++": (0.11, 0.17, 0.30, 0.47, 0.75, 0.36),
              "HLTP++ (h)": (0.12, 0.18, 0.32, 0.52, 0.89, 0.41)},
    "MoCAD": {"CS-LSTM": (1.45, 1.98, 2.94, 3.56, 4.49, 2.88),
              "HLTP++": (0.60, 0.81, 1.56, 2.40, 3.19, 1.71),
              "HLTP++ (h)": (0.64, 0.86, 1.62, 2.52, 3.35, 1.80)},
}

COMPLEXITY_SOURCE = "Table 'tab:parameters' (model complexity)"
# model -> (Param. (K), AVG RMSE NGSIM, HighD, MoCAD, Avg. IT (s))
COMPLEXITY: dict[str, tuple[float, float, float, float, float]] = {
    "CS-LSTM": (194.92, 2.29, 1.49, 2.88, 0.0259),
    "HLTP++": (129.60, 1.63, 0.36, 1.62, 0.0214),
    "HLTP++(SM)": (129.60, 1.76, 0.52, 1.75, 0.0214),
    "HLTP++(TM)": (453.45, 1.74, 0.47, 1.72, 0.0726),
}

ABLATION_SOURCE = "Table 2 (ablation results, NGSIM/HighD); G, the full model, is HLTP++ of Table 1"
# method -> dataset -> (1 s, ..., 5 s, AVG)
ABLATION: dict[str, dict[str, tuple[float, ...]]] = {
    "A": {"NGSIM": (0.52, 1.07, 1.68, 2.35, 3.24, 1.77), "HighD": (0.11, 0.18, 0.33, 0.49, 0.78, 0.38)},
    "B": {"NGSIM": (0.47, 1.03, 1.71, 2.40, 3.39, 1.80), "HighD": (0.11, 0.20, 0.34, 0.51, 0.80, 0.39)},
    "C": {"NGSIM": (0.53, 1.09, 1.74, 2.41, 3.32, 1.82), "HighD": (0.12, 0.23, 0.34, 0.49, 0.79, 0.39)},
    "D": {"NGSIM": (0.47, 1.10, 1.67, 2.34, 3.27, 1.77), "HighD": (0.11, 0.17, 0.32, 0.50, 0.79, 0.38)},
    "E": {"NGSIM": (0.49, 1.10, 1.81, 2.63, 3.67, 1.94), "HighD": (0.20, 0.26, 0.44, 0.72, 0.97, 0.52)},
    "F": {"NGSIM": (0.50, 1.06, 1.64, 2.33, 3.26, 1.76), "HighD": (0.16, 0.32, 0.45, 0.69, 0.98, 0.52)},
    "G": {"NGSIM": TABLE1["NGSIM"]["HLTP++"], "HighD": TABLE1["HighD"]["HLTP++"]},
}

FASNN_SOURCE = "Table 'fa-snn' (ablation study on FA-SNN; NGSIM)"
# model -> (RMSE 5 s, AVG)
FASNN: dict[str, tuple[float, float]] = {
    "FA-SNN": (3.02, 1.63),
    "F-SNN": (3.13, 1.70),
    "A-SNN": (3.11, 1.69),
    "SNN": (3.21, 1.73),
}

MISSING_SOURCE = "Table 'missing-data' (ablation results for missing data; NGSIM, HLTP++)"
# t_m (s) -> (1 s, ..., 5 s); the paper gives no AVG here
MISSING: dict[float, tuple[float, ...]] = {
    0.4: (0.46, 0.98, 1.53, 2.20, 3.07),
    0.8: (0.46, 0.99, 1.54, 2.21, 3.10),
    1.2: (0.47, 1.00, 1.57, 2.25, 3.15),
    1.6: (0.48, 1.03, 1.61, 2.31, 3.23),
    2.0: (0.50, 1.07, 1.67, 2.39, 3.32),
    2.4: (0.56, 1.17, 1.79, 2.54, 3.51),
}

KDM_CURVES_SOURCE = "Figure 'fig:kdm' (loss curves during training; the paper prints no numbers)"
