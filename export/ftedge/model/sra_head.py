"""SRA target-presence head: attention pooling of the CLS token over the search tokens,
then Linear-ReLU-Linear to 2 logits. presence = softmax(logits)[1].

Names follow the official `cls_head.*` keys (avgpool = the attention pool).
"""

from __future__ import annotations

import torch
from torch import nn


class AttentionPool(nn.Module):
    """The CLS token queries [CLS; search tokens] (plus a learned position table)."""

    def __init__(self, dim: int, num_tokens: int, num_heads: int) -> None:
        super().__init__()
        if dim % num_heads:
            raise ValueError(f"pool dim {dim} is not divisible by {num_heads} heads")
        self.num_heads = num_heads
        self.positional_embedding = nn.Parameter(torch.randn(num_tokens, dim) / dim**0.5)
        self.k_proj = nn.Linear(dim, dim)
        self.q_proj = nn.Linear(dim, dim)
        self.v_proj = nn.Linear(dim, dim)
        self.c_proj = nn.Linear(dim, dim)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        b, n, c = x.shape
        h, d = self.num_heads, c // self.num_heads
        x = x + self.positional_embedding
        q = self.q_proj(x[:, :1]).reshape(b, 1, h, d).transpose(1, 2)
        k = self.k_proj(x).reshape(b, n, h, d).transpose(1, 2)
        v = self.v_proj(x).reshape(b, n, h, d).transpose(1, 2)
        attn = ((q @ k.transpose(-2, -1)) * d**-0.5).softmax(dim=-1)
        return self.c_proj((attn @ v).transpose(1, 2).reshape(b, c))


class PresenceHead(nn.Module):
    def __init__(self, dim: int, num_search_tokens: int, num_heads: int) -> None:
        super().__init__()
        self.num_search_tokens = num_search_tokens
        self.avgpool = AttentionPool(dim, num_search_tokens + 1, num_heads)
        self.mlp_head = nn.Sequential(nn.Linear(dim, dim), nn.ReLU(), nn.Linear(dim, 2))

    def forward(self, tokens_before_norm: torch.Tensor) -> torch.Tensor:
        """[B, 1+Nz+Nx, C] tokens (before the final norm) -> [B, 2] presence logits."""
        pooled_input = torch.cat(
            [tokens_before_norm[:, :1], tokens_before_norm[:, -self.num_search_tokens:]], dim=1
        )
        return self.mlp_head(self.avgpool(pooled_input))
