"""One-stream ViT backbone: [CLS, template, search] tokens through plain ViT blocks.

Parameter names follow the official FocusTrack state dict (`backbone.*`), so official
checkpoints load with strict=True.
"""

from __future__ import annotations

import math

import torch
from torch import nn

from ftedge.model.presets import ModelConfig


class PatchEmbed(nn.Module):
    def __init__(self, in_chans: int, embed_dim: int, patch_size: int) -> None:
        super().__init__()
        self.proj = nn.Conv2d(in_chans, embed_dim, kernel_size=patch_size, stride=patch_size)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.proj(x).flatten(2).transpose(1, 2)  # B,C,H,W -> B,N,C


class SelfAttention(nn.Module):
    def __init__(self, dim: int, num_heads: int) -> None:
        super().__init__()
        if dim % num_heads:
            raise ValueError(f"embedding dim {dim} is not divisible by {num_heads} heads")
        self.num_heads = num_heads
        self.scale = (dim // num_heads) ** -0.5
        self.qkv = nn.Linear(dim, dim * 3)
        self.proj = nn.Linear(dim, dim)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        b, n, c = x.shape
        qkv = self.qkv(x).reshape(b, n, 3, self.num_heads, c // self.num_heads).permute(2, 0, 3, 1, 4)
        q, k, v = qkv[0], qkv[1], qkv[2]
        attn = ((q @ k.transpose(-2, -1)) * self.scale).softmax(dim=-1)
        return self.proj((attn @ v).transpose(1, 2).reshape(b, n, c))


class ErfGelu(nn.Module):
    """nn.GELU() (the exact, erf form), written as x * 0.5 * (1 + erf(x / sqrt 2)) in that order.

    nn.GELU exports as ((1 + erf) * 0.5) * x, which ONNX Runtime's GeluFusion does not match,
    so its five ops ran one by one: 18 of vitb's 306 ms per SRA frame, where the fused Gelu
    takes 6 (benchmarks/int8_speed_experiments.md). Same function, same parameters (none).
    """

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return x * 0.5 * (1.0 + torch.erf(x / math.sqrt(2.0)))


class Mlp(nn.Module):
    def __init__(self, dim: int, hidden: int) -> None:
        super().__init__()
        self.fc1 = nn.Linear(dim, hidden)
        self.act = ErfGelu()
        self.fc2 = nn.Linear(hidden, dim)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.fc2(self.act(self.fc1(x)))


class Block(nn.Module):
    """Pre-norm transformer block (timm ViT layout)."""

    def __init__(self, dim: int, num_heads: int, mlp_ratio: float) -> None:
        super().__init__()
        self.norm1 = nn.LayerNorm(dim, eps=1e-6)
        self.attn = SelfAttention(dim, num_heads)
        self.norm2 = nn.LayerNorm(dim, eps=1e-6)
        self.mlp = Mlp(dim, int(dim * mlp_ratio))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = x + self.attn(self.norm1(x))
        return x + self.mlp(self.norm2(x))


class ViTBackbone(nn.Module):
    def __init__(self, cfg: ModelConfig, in_chans: int = 3) -> None:
        super().__init__()
        c = cfg.embed_dim
        self.cfg = cfg
        self.patch_embed = PatchEmbed(in_chans, c, cfg.patch_size)
        self.cls_token = nn.Parameter(torch.zeros(1, 1, c))
        # ImageNet position table kept only so official state dicts load strictly.
        self.pos_embed = nn.Parameter(torch.zeros(1, cfg.pretrain_grid**2 + 1, c))
        # Template/search identity embeddings ("temporal" in the official code).
        self.temporal_pos_embed_x = nn.Parameter(torch.zeros(1, 1, c))
        self.temporal_pos_embed_z = nn.Parameter(torch.zeros(1, 1, c))
        self.pos_embed_z = nn.Parameter(torch.zeros(1, cfg.num_template_tokens, c))
        self.pos_embed_x = nn.Parameter(torch.zeros(1, cfg.num_search_tokens, c))
        self.cls_pos_embed = nn.Parameter(torch.zeros(1, 1, c))
        self.blocks = nn.ModuleList(Block(c, cfg.num_heads, cfg.mlp_ratio) for _ in range(cfg.depth))
        self.norm = nn.LayerNorm(c, eps=1e-6)
        if not cfg.atm_layers or cfg.atm_layers[-1] != cfg.depth - 1:
            raise ValueError(f"preset {cfg.name}: the last ATM layer must be the final block")

    def forward(
        self, template: torch.Tensor, search: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor, list[torch.Tensor]]:
        """Returns (normed tokens, tokens before the final norm, ATM search features)."""
        z = self.patch_embed(template) + self.pos_embed_z + self.temporal_pos_embed_z
        x = self.patch_embed(search) + self.pos_embed_x + self.temporal_pos_embed_x
        cls = (self.cls_token + self.cls_pos_embed).expand(x.shape[0], -1, -1)
        tokens = torch.cat([cls, z, x], dim=1)

        n_search = self.cfg.num_search_tokens
        atm_features: list[torch.Tensor] = []
        for i, block in enumerate(self.blocks):
            tokens = block(tokens)
            if i in self.cfg.atm_layers[:-1]:
                atm_features.append(tokens[:, -n_search:])
        normed = self.norm(tokens)
        atm_features.append(normed[:, -n_search:])
        return normed, tokens, atm_features
