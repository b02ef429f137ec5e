"""The FocusTrack model: ViT backbone + SRA presence head + ATM decoder + centre head."""

from __future__ import annotations

from typing import NamedTuple

import torch
from torch import nn

from ftedge.model.atm import ATMDecoder
from ftedge.model.backbone import ViTBackbone
from ftedge.model.center_head import CenterHead, score_from_logits
from ftedge.model.presets import ModelConfig
from ftedge.model.sra_head import PresenceHead

IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)


class SraOutputs(NamedTuple):
    """What the fast graph gives: everything except ATM's mask."""

    centre_logits: torch.Tensor  # [B,1,g,g], before the sigmoid
    size_map: torch.Tensor  # [B,2,g,g], sigmoid
    offset_map: torch.Tensor  # [B,2,g,g], raw
    presence_logits: torch.Tensor  # [B,2]; presence = softmax[...,1]
    atm_features: list[torch.Tensor]  # search tokens of the ATM layers, shallowest first


class FocusTrack(nn.Module):
    def __init__(self, cfg: ModelConfig) -> None:
        super().__init__()
        self.cfg = cfg
        self.backbone = ViTBackbone(cfg)
        self.decoder = ATMDecoder(
            in_dim=cfg.embed_dim, dim=cfg.atm_dim, num_heads=cfg.atm_heads, depth=cfg.atm_depth,
            num_stages=len(cfg.atm_layers), search_grid=cfg.search_grid, search_size=cfg.search_size,
        )
        self.box_head = CenterHead(cfg.embed_dim, cfg.head_channels)
        self.cls_head = PresenceHead(cfg.embed_dim, cfg.num_search_tokens, cfg.pool_heads)

    def forward_sra(self, template: torch.Tensor, search: torch.Tensor) -> SraOutputs:
        normed, before_norm, atm_features = self.backbone(template, search)
        g = self.cfg.search_grid
        search_tokens = normed[:, -self.cfg.num_search_tokens:]
        feat = search_tokens.transpose(1, 2).reshape(search_tokens.shape[0], -1, g, g)
        centre_logits, size_map, offset_map = self.box_head(feat)
        return SraOutputs(centre_logits, size_map, offset_map, self.cls_head(before_norm), atm_features)

    def forward_atm(
        self, atm_features: list[torch.Tensor], full_mask: bool = False
    ) -> tuple[torch.Tensor, torch.Tensor | None]:
        return self.decoder(atm_features, full_mask=full_mask)

    def forward(
        self, template: torch.Tensor, search: torch.Tensor, use_atm: bool = True
    ) -> dict[str, torch.Tensor]:
        """Full model as the official tracker runs it (3-channel ImageNet-normalised crops)."""
        sra = self.forward_sra(template, search)
        mask = self.forward_atm(sra.atm_features)[0] if use_atm else None
        out = {
            "score_map": score_from_logits(sra.centre_logits, mask),
            "size_map": sra.size_map,
            "offset_map": sra.offset_map,
            "presence_logits": sra.presence_logits,
        }
        if mask is not None:
            out["mask"] = mask
        return out


def init_weights(model: FocusTrack) -> FocusTrack:
    """Initialisation in the official spirit (truncated-normal ViT, xavier heads), drawn from
    torch's global RNG (build_model seeds it)."""
    for module in model.modules():
        if isinstance(module, nn.Linear):
            nn.init.trunc_normal_(module.weight, std=0.02)
            if module.bias is not None:
                nn.init.zeros_(module.bias)
        elif isinstance(module, (nn.LayerNorm, nn.BatchNorm2d)):
            nn.init.ones_(module.weight)
            nn.init.zeros_(module.bias)
    bb = model.backbone
    for p in (bb.cls_token, bb.pos_embed, bb.pos_embed_z, bb.pos_embed_x, bb.cls_pos_embed):
        nn.init.trunc_normal_(p, std=0.02)
    nn.init.normal_(bb.temporal_pos_embed_x)
    nn.init.normal_(bb.temporal_pos_embed_z)
    for p in model.box_head.parameters():
        if p.dim() > 1:
            nn.init.xavier_uniform_(p)
    nn.init.normal_(model.decoder.q.weight)
    pool = model.cls_head.avgpool
    std = pool.c_proj.in_features**-0.5
    for lin in (pool.q_proj, pool.k_proj, pool.v_proj, pool.c_proj):
        nn.init.normal_(lin.weight, std=std)
    nn.init.normal_(pool.positional_embedding, std=pool.positional_embedding.shape[1] ** -0.5)
    return model


def build_model(cfg: ModelConfig, seed: int | None = 0) -> FocusTrack:
    """A model in eval mode; seeded random weights unless seed is None (left as constructed).

    Construction runs under the seed too: the layers init_weights leaves alone (Convs, the
    decoder's nn.MultiheadAttention) keep their constructors' random values, which would
    otherwise come from the caller's global RNG and differ between two calls in one process.
    """
    if seed is None:
        return FocusTrack(cfg).eval()
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        model = FocusTrack(cfg)
        torch.manual_seed(seed)  # the initialisation's draws start from the seed too
        return init_weights(model).eval()
