"""The Free Form Kinematic Self-Model (paper, Methods "Model Architecture", Extended Data Fig. 3).

    X' (3) --PE 5 freq--> 33 --coordinate encoder--> 128 -+
                                                           +-> 256 --predictive module--> (visibility, raw density B)
    A2, A3 (2, rad) --PE--> 22 --kinematic encoder--> 128 -+

    density = 1 - exp(-ReLU(B)),  visibility = sigmoid(.)

Coordinates are divided by the reach (the radius of the ball around J the robot stays in) before
the positional encoding, so that they lie in [-1, 1] as NeRF's do; angles enter in radians.

Speed without changing the model: the first layer of the predictive module acts on the
concatenation [c, k] of coordinate and kinematic features, W [c; k] + b = W_c c + (W_k k + b),
and k is the same for every point of one image. :meth:`FFKSM.image_bias` computes W_k k + b once
per image; :meth:`FFKSM.points` then costs only the coordinate path per point. The result equals
the plain forward pass (``tests/test_model.py``). Notebook ``03_self_model`` explains the model.

Explained in chapter 3 (``notebooks/03_self_model``).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, replace

import torch
from torch import nn

from ffksm_lite.config import option

__all__ = ["ModelConfig", "positional_encoding", "FFKSM", "density_from_raw", "occupancy_from_heads"]


@dataclass(frozen=True)
class ModelConfig:
    """The FFKSM's shape (chapter 3, the paper's Fig. 2): encoders, widths, and the ball it covers."""

    n_frequencies: int = option(5, "positional-encoding frequencies of both encoders (the paper's 5)")
    coord_width: int = option(128, "width of the coordinate encoder")
    kin_width: int = option(128, "width of the kinematic encoder")
    head_widths: tuple[int, ...] = option((128, 64), "widths of the predictive module's hidden layers")
    reach_m: float | None = option(
        None,
        "radius of the ball around J the model covers, coordinates scaled by 1 / reach "
        "(default: the robot's, RobotModel.reach_ball_m: its farthest moving geometry from J plus 5 percent, to the cm; the book's arms 0.36)",
    )
    # Initial biases of the two outputs (the initialisation, not the model). Zero, not PyTorch's
    # random default: with random biases one run collapsed to all black four times in a row; a
    # low visibility start (-4 or -6, density +1) learnt slower (val MSE 0.023 vs 0.016 after
    # 400 steps on book-scale arm2 data, one seed each).
    init_visibility_bias: float = option(0.0, "initial bias of the visibility output")
    init_density_bias: float = option(0.0, "initial bias of the raw density output")

    def __post_init__(self):
        if self.n_frequencies < 0 or self.coord_width < 1 or self.kin_width < 1 or not self.head_widths:
            raise ValueError(f"bad model config {self}")
        if min(self.head_widths) < 1:
            raise ValueError(f"head_widths must be whole numbers >= 1 (a layer of that many units), got {list(self.head_widths)}")
        if self.reach_m is not None and not (math.isfinite(self.reach_m) and self.reach_m > 0):
            raise ValueError(f"reach_m must be a positive length in metres, got {self.reach_m}")

    def for_robot(self, robot) -> ModelConfig:
        """This config with ``reach_m`` set from ``robot`` where it is not set; refuses a ball
        that would cut off part of the robot (its farthest moving geometry from J)."""
        if self.reach_m is None:
            return replace(self, reach_m=robot.reach_ball_m())
        farthest = robot.farthest_from_J_m()  # (only here: reach_ball_m walks the same grid)
        if self.reach_m < farthest:
            raise ValueError(
                f"reach_m {self.reach_m:g} m would cut off part of {robot.name}: its moving geometry gets "
                f"{farthest:.3f} m from J; leave reach_m unset to take the robot's ({robot.reach_ball_m():g} m)"
            )
        return self

    def to_dict(self) -> dict:
        d = asdict(self)
        d["head_widths"] = list(self.head_widths)
        return d

    @classmethod
    def from_dict(cls, d: dict) -> ModelConfig:
        return cls(**{**d, "head_widths": tuple(d["head_widths"])})


def positional_encoding(x: torch.Tensor, n_frequencies: int) -> torch.Tensor:
    """gamma(x) = [x, sin(2^k pi x), cos(2^k pi x) for k < n]: (..., d) -> (..., d (1 + 2n))."""
    if n_frequencies == 0:
        return x
    freqs = (2.0 ** torch.arange(n_frequencies, dtype=x.dtype, device=x.device)) * torch.pi
    xf = x[..., None, :] * freqs[:, None]  # (..., n, d)
    return torch.cat([x, torch.sin(xf).flatten(-2), torch.cos(xf).flatten(-2)], dim=-1)


def density_from_raw(raw: torch.Tensor) -> torch.Tensor:
    """The paper's density: 1 - exp(-ReLU(B))."""
    return 1.0 - torch.exp(-torch.relu(raw))


def occupancy_from_heads(visibility: torch.Tensor, raw_density: torch.Tensor) -> torch.Tensor:
    """The book's 3D body from the network's two heads: occupancy = visibility * density =
    sigmoid(a) * (1 - exp(-ReLU(B))) (:meth:`~ffksm_lite.selfmodel.view.SelfModel.occupancy` asks it
    of points in the world frame).

    The image loss fixes only this product along each ray (OM's pixel is its sum), so it, not
    density alone, is what the self-model knows of its body (chapters 5, 6 and 7 threshold it).
    Computed in float32, also under bfloat16 autocast.
    """
    return visibility.float() * density_from_raw(raw_density.float())


class FFKSM(nn.Module):
    """Occupancy of a point X' given joint angles (A2, A3): visibility and raw density."""

    def __init__(self, config: ModelConfig | None = None):
        super().__init__()
        self.config = cfg = config or ModelConfig()
        if cfg.reach_m is None:
            raise ValueError(
                "ModelConfig.reach_m is not set: it is the robot's (ModelConfig().for_robot(robot)); train() sets it from the dataset"
            )
        d_coord = 3 * (1 + 2 * cfg.n_frequencies)
        d_kin = 2 * (1 + 2 * cfg.n_frequencies)
        self.coord_encoder = nn.Sequential(
            nn.Linear(d_coord, cfg.coord_width), nn.ReLU(), nn.Linear(cfg.coord_width, cfg.coord_width), nn.ReLU()
        )
        self.kin_encoder = nn.Sequential(
            nn.Linear(d_kin, cfg.kin_width), nn.ReLU(), nn.Linear(cfg.kin_width, cfg.kin_width), nn.ReLU()
        )
        widths = (cfg.coord_width + cfg.kin_width, *cfg.head_widths)
        self.head_in = nn.Linear(widths[0], widths[1])
        layers = []
        for a, b in zip(widths[1:-1], widths[2:], strict=True):
            layers += [nn.ReLU(), nn.Linear(a, b)]
        self.head_rest = nn.Sequential(*layers, nn.ReLU(), nn.Linear(widths[-1], 2))
        with torch.no_grad():
            self.head_rest[-1].bias.copy_(torch.tensor([cfg.init_visibility_bias, cfg.init_density_bias]))

    # --- the fast path: kinematic features once per image ---------------------------------
    def image_bias(self, a23_rad: torch.Tensor) -> torch.Tensor:
        """W_k k(A2, A3) + b for each image: angles (B, 2) in radians -> (B, head width)."""
        k = self.kin_encoder(positional_encoding(a23_rad, self.config.n_frequencies))
        W_k = self.head_in.weight[:, self.config.coord_width :]
        return k @ W_k.T + self.head_in.bias

    def coordinate_features(self, X_virtual: torch.Tensor) -> torch.Tensor:
        """The coordinate half of the predictive module's first layer, W_c c(X'): (..., 3) -> (..., head width)."""
        c = self.coord_encoder(positional_encoding(X_virtual / self.config.reach_m, self.config.n_frequencies))
        return c @ self.head_in.weight[:, : self.config.coord_width].T

    def heads(self, first_layer: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Both heads from the predictive module's first layer (before its ReLU): visibility in
        [0, 1] and raw density, each of the input's shape less its last axis."""
        out = self.head_rest(first_layer)
        return torch.sigmoid(out[..., 0]), out[..., 1]

    def points(self, X_virtual: torch.Tensor, image_bias: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Visibility (B, P) in [0, 1] and raw density (B, P) for points X' (B, P, 3) of B images."""
        return self.heads(self.coordinate_features(X_virtual) + image_bias[:, None, :])

    # --- the plain forward pass (the paper's, per point) -----------------------------------
    def forward(self, X_virtual: torch.Tensor, a23_rad: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Per point: X' (N, 3) and angles (N, 2) -> visibility (N,), raw density (N,)."""
        c = self.coord_encoder(positional_encoding(X_virtual / self.config.reach_m, self.config.n_frequencies))
        k = self.kin_encoder(positional_encoding(a23_rad, self.config.n_frequencies))
        return self.heads(self.head_in(torch.cat([c, k], dim=-1)))

    def n_parameters(self) -> int:
        return sum(p.numel() for p in self.parameters())

    def size_bytes(self) -> int:
        """Size of the float32 weights (what the paper's 333 KB counts)."""
        return sum(p.numel() * 4 for p in self.parameters())
