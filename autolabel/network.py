"""Virtual distance sensors and the MLP that maps their readings to marker positions."""
from __future__ import annotations

import torch
from torch import nn


def sensor_readings(box_points: torch.Tensor, grid: tuple[int, int, int]) -> torch.Tensor:
    """Readings `[B, S]` of sensors at the unit-cube centres of `grid`: s = sum_i exp(-d_i^2).

    `box_points` is `[B, N, 3]` in box units, NaN for absent points. The Gaussian separates
    per axis, so the sum is a product of three small factor tables contracted over points.
    """
    valid = ~torch.isnan(box_points[..., :1])
    pts = torch.nan_to_num(box_points)
    factors = []
    for axis, n in enumerate(grid):
        centres = torch.arange(n, dtype=pts.dtype, device=pts.device) + 0.5
        factors.append(torch.exp(-(pts[..., axis : axis + 1] - centres) ** 2))
    fx, fy, fz = factors
    xy = ((fx * valid).unsqueeze(-1) * fy.unsqueeze(-2)).flatten(2)  # [B, N, gx*gy], absent points 0
    return torch.bmm(xy.transpose(1, 2), fz).flatten(1)  # [B, gx*gy*gz]


class MarkerNet(nn.Module):
    """MLP from sensor readings (scaled to 0.25-0.75) to marker coordinates (scaled likewise)."""

    def __init__(self, n_inputs: int, n_outputs: int, hidden: tuple[int, ...]):
        super().__init__()
        layers: list[nn.Module] = []
        width = n_inputs
        for size in hidden:
            layers += [nn.Linear(width, size), nn.SiLU()]
            width = size
        layers.append(nn.Linear(width, n_outputs))
        self.layers = nn.Sequential(*layers)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.layers(x)
