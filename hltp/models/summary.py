"""Parameter counts of a model: in all, per top-level module, and as a table.

>>> from torch import nn
>>> model = nn.Sequential(nn.Linear(4, 3), nn.ReLU(), nn.Linear(3, 1))
>>> parameter_counts(model), count_parameters(model)
({'0': 15, '1': 0, '2': 4}, 19)
>>> print(parameter_table("mlp", parameter_counts(model)))
mlp    parameters
-----  ----------
0              15
1               0
2               4
-----  ----------
total          19
"""

from __future__ import annotations

from torch import nn

# Row name for parameters registered on the model itself rather than on a child module.
OWN = "(own)"


def parameter_counts(model: nn.Module) -> dict[str, int]:
    """Exact number of parameters of each top-level child of ``model`` (shared ones counted once).

    Parameters held by ``model`` directly appear under :data:`OWN`; the
    values add up to the model's total.
    """
    seen: set[int] = set()
    counts: dict[str, int] = {}

    def count(params) -> int:
        n = 0
        for p in params:
            if id(p) not in seen:
                seen.add(id(p))
                n += p.numel()
        return n

    own = count(model.parameters(recurse=False))
    for name, child in model.named_children():
        counts[name] = count(child.parameters())
    if own:
        counts[OWN] = own
    return counts


def count_parameters(model: nn.Module) -> int:
    """Exact number of parameters of ``model``, shared ones counted once: the one count
    that ``hltp params``, evaluation reports and exports give."""
    return sum(parameter_counts(model).values())


def parameter_table(title: str, counts: dict[str, int]) -> str:
    """A plain-text table of ``counts`` with a total row."""
    rows = [(name, str(n)) for name, n in counts.items()]
    total = str(sum(counts.values()))
    width = max([len(title), len("total")] + [len(r[0]) for r in rows])
    num = max([len("parameters"), len(total)] + [len(r[1]) for r in rows])
    line = f"{'-' * width}  {'-' * num}"
    out = [f"{title:<{width}}  {'parameters':>{num}}", line]
    out += [f"{name:<{width}}  {n:>{num}}" for name, n in rows]
    out += [line, f"{'total':<{width}}  {total:>{num}}"]
    return "\n".join(out)
