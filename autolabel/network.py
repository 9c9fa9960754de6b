"""Virtual distance sensors and the MLP that maps their readings to marker positions (numpy;
torch only builds and trains the MLP)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from autolabel.jit import njit


def sensor_readings(box_points: np.ndarray, grid: tuple[int, int, int]) -> np.ndarray:
    """Readings `[B, S]` of sensors at the unit-cube centres of `grid`: s = sum_i exp(-d_i^2).

    `box_points` is `[B, N, 3]` in box units, NaN for absent points. The Gaussian separates
    per axis, so the sum is a product of three small factor tables contracted over points.
    """
    valid = ~np.isnan(box_points[..., 0])
    fx, fy, fz = (_gaussians(box_points[..., axis], np.arange(n, dtype=box_points.dtype) + 0.5)
                  for axis, n in enumerate(grid))
    xy = _outer(fx, fy, valid)  # [B, N, gx*gy], absent 0
    return np.matmul(xy.transpose(0, 2, 1), fz).reshape(len(box_points), -1)  # [B, gx*gy*gz]


def _gaussians(values: np.ndarray, centres: np.ndarray) -> np.ndarray:
    """exp(-(v - c)^2) `[B, N, C]` of coordinates `[B, N]` (NaN: 0) and sensor centres `[C]`."""
    out = _minus_squared(values, centres)
    return np.exp(out, out=out)


@njit(cache=True)
def _minus_squared(values, centres):  # pragma: no cover - compiled
    """-(v - c)^2, v as np.nan_to_num has it, in the dtype of both: numpy's result to the bit,
    without its three temporaries."""
    out = np.empty((values.shape[0], values.shape[1], len(centres)), dtype=values.dtype)
    for b in range(values.shape[0]):
        for n in range(values.shape[1]):
            v = values[b, n]
            for k in range(len(centres)):
                d = -centres[k] if np.isnan(v) else v - centres[k]  # 0 - c is -c
                out[b, n, k] = -(d * d)
    return out


@njit(cache=True)
def _outer(fx, fy, valid):  # pragma: no cover - compiled
    """fx[b, n, i] * fy[b, n, j] at `[b, n, i * gy + j]`, 0 where the point is not `valid`."""
    n_frames, n_points, gx = fx.shape
    gy = fy.shape[2]
    out = np.zeros((n_frames, n_points, gx * gy), dtype=fx.dtype)
    for b in range(n_frames):
        for n in range(n_points):
            if valid[b, n]:
                for i in range(gx):
                    for j in range(gy):
                        out[b, n, i * gy + j] = fx[b, n, i] * fy[b, n, j]
    return out


@dataclass(frozen=True)
class MarkerNet:
    """MLP from sensor readings (scaled to 0.25-0.75) to marker coordinates (scaled likewise):
    linear layers `weights[i]` `[out, in]` and `biases[i]`, with SiLU between them."""

    weights: tuple[np.ndarray, ...]
    biases: tuple[np.ndarray, ...]

    def __call__(self, x: np.ndarray) -> np.ndarray:
        for i, (weight, bias) in enumerate(zip(self.weights, self.biases)):
            x = x @ weight.T
            x += bias
            if i < len(self.weights) - 1:  # SiLU, as torch's: x * sigmoid(x) = x / (1 + exp(-x)), in place
                below = np.negative(x)
                with np.errstate(over="ignore"):  # exp(-x) = inf: SiLU(x) = -0, as it should
                    np.exp(below, out=below)
                below += 1
                x /= below
        return x

    @classmethod
    def from_torch(cls, layers) -> "MarkerNet":
        """The trained weights of `torch_layers`' module, as float32 arrays."""
        linear = [layer for layer in layers if hasattr(layer, "weight")]
        return cls(tuple(layer.weight.detach().numpy().copy() for layer in linear),
                   tuple(layer.bias.detach().numpy().copy() for layer in linear))


def torch_layers(n_inputs: int, n_outputs: int, hidden: tuple[int, ...]):
    """The MLP as a torch module, to train (imports torch)."""
    from torch import nn

    layers: list[nn.Module] = []
    width = n_inputs
    for size in hidden:
        layers += [nn.Linear(width, size), nn.SiLU()]
        width = size
    layers.append(nn.Linear(width, n_outputs))
    return nn.Sequential(*layers)
