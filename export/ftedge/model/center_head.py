"""OSTrack-style centre head: centre, offset and size branches over the 16x16 search map.

As in the official code the size map goes through a clamped sigmoid and the offset map is
returned raw; the centre map is returned as logits so ATM's mask can multiply it before the
sigmoid (score_from_logits).
"""

from __future__ import annotations

import torch
from torch import nn

SCORE_CLAMP = 1e-4  # the official _sigmoid clamps to [1e-4, 1 - 1e-4]


def clamped_sigmoid(x: torch.Tensor) -> torch.Tensor:
    return x.sigmoid().clamp(SCORE_CLAMP, 1.0 - SCORE_CLAMP)


def score_from_logits(centre_logits: torch.Tensor, mask: torch.Tensor | None) -> torch.Tensor:
    """score = sigmoid(logits * mask) with ATM, sigmoid(logits) without (both clamped)."""
    return clamped_sigmoid(centre_logits if mask is None else centre_logits * mask)


def _conv_bn_relu(cin: int, cout: int) -> nn.Sequential:
    return nn.Sequential(nn.Conv2d(cin, cout, 3, padding=1), nn.BatchNorm2d(cout), nn.ReLU())


class CenterHead(nn.Module):
    def __init__(self, in_dim: int, channels: int) -> None:
        super().__init__()
        widths = [in_dim, channels, channels // 2, channels // 4, channels // 8]
        for branch, out_ch in (("ctr", 1), ("offset", 2), ("size", 2)):
            for i in range(4):
                self.add_module(f"conv{i + 1}_{branch}", _conv_bn_relu(widths[i], widths[i + 1]))
            self.add_module(f"conv5_{branch}", nn.Conv2d(widths[4], out_ch, 1))
        for p in self.parameters():
            if p.dim() > 1:
                nn.init.xavier_uniform_(p)

    def _branch(self, name: str, x: torch.Tensor) -> torch.Tensor:
        for i in range(1, 6):
            x = getattr(self, f"conv{i}_{name}")(x)
        return x

    def forward(self, feat: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """feat [B,C,g,g] -> (centre logits [B,1,g,g], size [B,2,g,g], offset [B,2,g,g])."""
        return (
            self._branch("ctr", feat),
            clamped_sigmoid(self._branch("size", feat)),
            self._branch("offset", feat),
        )
