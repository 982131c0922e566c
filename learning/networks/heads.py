"""The MLP head of the learners' descriptors: DAGDiff's energy, FC and collision heads and the
CGDF-Classifier's (the released DAGDiff heads' form)."""

from __future__ import annotations

from torch import nn


def mlp_head(width_in: int, widths: tuple[int, ...]) -> nn.Sequential:
    """Bias-free Linear + LayerNorm + ELU per hidden width, then Linear to one output."""
    layers: list[nn.Module] = []
    for width in widths:
        layers += [nn.Linear(width_in, width, bias=False), nn.LayerNorm(width), nn.ELU()]
        width_in = width
    layers.append(nn.Linear(width_in, 1))
    return nn.Sequential(*layers)
