"""ATM: the SegViT-style attention-to-mask decoder over three backbone layers.

Deepest stage first. Each stage projects its search tokens (Linear + LayerNorm) and runs a
stack of post-norm decoder layers on a single learned class query. The last layer's
cross-attention scores (head-averaged, scaled, before the softmax) are that stage's map;
mask = sigmoid(sum of stage maps) * P(UAV) from the last stage's query.

Names follow the official `decoder.*` keys.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn


class QuerySelfAttention(nn.Module):
    """Self-attention laid out like nn.MultiheadAttention (in_proj_weight, out_proj)."""

    def __init__(self, dim: int, num_heads: int) -> None:
        super().__init__()
        self.num_heads = num_heads
        self.in_proj_weight = nn.Parameter(torch.empty(3 * dim, dim))
        self.in_proj_bias = nn.Parameter(torch.zeros(3 * dim))
        self.out_proj = nn.Linear(dim, dim)
        nn.init.xavier_uniform_(self.in_proj_weight)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        b, n, c = x.shape
        h, d = self.num_heads, c // self.num_heads
        q, k, v = F.linear(x, self.in_proj_weight, self.in_proj_bias).chunk(3, dim=-1)
        q, k, v = (t.reshape(b, n, h, d).transpose(1, 2) for t in (q, k, v))
        attn = ((q @ k.transpose(-2, -1)) * d**-0.5).softmax(dim=-1)
        return self.out_proj((attn @ v).transpose(1, 2).reshape(b, n, c))


class CrossAttention(nn.Module):
    """Query-to-search attention that also returns its pre-softmax score map."""

    def __init__(self, dim: int, num_heads: int) -> None:
        super().__init__()
        self.num_heads = num_heads
        self.q = nn.Linear(dim, dim)
        self.k = nn.Linear(dim, dim)
        self.v = nn.Linear(dim, dim)
        self.proj = nn.Linear(dim, dim)

    def forward(self, query: torch.Tensor, memory: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        b, nq, c = query.shape
        nk = memory.shape[1]
        h, d = self.num_heads, c // self.num_heads
        q = self.q(query).reshape(b, nq, h, d).transpose(1, 2)
        k = self.k(memory).reshape(b, nk, h, d).transpose(1, 2)
        v = self.v(memory).reshape(b, nk, h, d).transpose(1, 2)
        scores = (q @ k.transpose(-2, -1)) * d**-0.5  # B,h,Nq,Nk
        out = (scores.softmax(dim=-1) @ v).transpose(1, 2).reshape(b, nq, c)
        return self.proj(out), scores.mean(dim=1)


class DecoderLayer(nn.Module):
    """Post-norm layer: self-attn, cross-attn, ReLU FFN (x4), each followed by LayerNorm."""

    def __init__(self, dim: int, num_heads: int) -> None:
        super().__init__()
        self.self_attn = QuerySelfAttention(dim, num_heads)
        self.multihead_attn = CrossAttention(dim, num_heads)
        self.linear1 = nn.Linear(dim, dim * 4)
        self.linear2 = nn.Linear(dim * 4, dim)
        self.norm1 = nn.LayerNorm(dim)
        self.norm2 = nn.LayerNorm(dim)
        self.norm3 = nn.LayerNorm(dim)

    def forward(self, query: torch.Tensor, memory: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        query = self.norm1(query + self.self_attn(query))
        attended, scores = self.multihead_attn(query, memory)
        query = self.norm2(query + attended)
        query = self.norm3(query + self.linear2(F.relu(self.linear1(query))))
        return query, scores


class DecoderStack(nn.Module):
    def __init__(self, dim: int, num_heads: int, depth: int) -> None:
        super().__init__()
        self.layers = nn.ModuleList(DecoderLayer(dim, num_heads) for _ in range(depth))

    def forward(self, query: torch.Tensor, memory: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        scores = query.new_zeros(())
        for layer in self.layers:
            query, scores = layer(query, memory)
        return query, scores  # scores of the last layer, as the official decoder returns


class ATMDecoder(nn.Module):
    def __init__(
        self, in_dim: int, dim: int, num_heads: int, depth: int, num_stages: int,
        search_grid: int, search_size: int,
    ) -> None:
        super().__init__()
        if dim % num_heads:
            raise ValueError(f"ATM dim {dim} is not divisible by {num_heads} heads")
        self.num_stages = num_stages
        self.search_grid = search_grid
        self.search_size = search_size
        for i in range(1, num_stages + 1):
            self.add_module(f"input_proj_{i}", nn.Linear(in_dim, dim))
            self.add_module(f"proj_norm_{i}", nn.LayerNorm(dim))
            self.add_module(f"decoder_{i}", DecoderStack(dim, num_heads, depth))
        self.q = nn.Embedding(1, dim)  # the single class query (UAV)
        self.class_embed = nn.Linear(dim, 2)  # [UAV, no-object]

    def forward(
        self, features: list[torch.Tensor], full_mask: bool = False
    ) -> tuple[torch.Tensor, torch.Tensor | None]:
        """features: search tokens [B, Nx, C], shallowest first (as the backbone gives them).

        Returns the 16x16 mask [B,1,g,g] and, if asked, its bilinear 256x256 upsampling.
        """
        b = features[0].shape[0]
        query = self.q.weight.unsqueeze(0).expand(b, -1, -1)
        stage_maps = []
        for i, feat in enumerate(reversed(features), start=1):
            memory = getattr(self, f"proj_norm_{i}")(getattr(self, f"input_proj_{i}")(feat))
            query, scores = getattr(self, f"decoder_{i}")(query, memory)
            stage_maps.append(scores)
        g = self.search_grid
        summed = torch.stack(stage_maps).sum(dim=0).reshape(b, 1, g, g)
        p_uav = self.class_embed(query).softmax(dim=-1)[..., :1]  # B,1,1
        mask = summed.sigmoid() * p_uav.unsqueeze(-1)
        mask_full = None
        if full_mask:
            mask_full = F.interpolate(
                mask, size=(self.search_size, self.search_size), mode="bilinear", align_corners=False
            )
        return mask, mask_full
