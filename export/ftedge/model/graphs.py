"""The exported graphs: the fast SRA graph, the optional ATM graph, and the monolithic
reference graph that proves the split. Also the thermal-native input folding.
"""

from __future__ import annotations

import copy
from collections.abc import Sequence
from dataclasses import dataclass

import torch
from torch import nn

from ftedge.model.center_head import score_from_logits
from ftedge.model.focustrack import IMAGENET_MEAN, IMAGENET_STD, FocusTrack

SRA_HEAD_OUTPUTS = ("centre_logits", "size_map", "offset_map", "presence_logits")
ATM_MASK = "mask"
ATM_MASK_FULL = "mask_full"
MONOLITHIC_OUTPUTS = ("score_map", "size_map", "offset_map", "presence_logits", "mask")


def feature_names(model: FocusTrack) -> list[str]:
    """Names of the SRA->ATM feature tensors, by 1-based layer number (feat_l6, ...)."""
    return [f"feat_l{n}" for n in model.cfg.atm_layer_numbers]


@dataclass(frozen=True)
class InputLayout:
    """How a crop becomes a graph input."""

    channels: int  # 1: thermal-native grey 0..255; 3: ImageNet-normalised RGB
    description: str

    @property
    def thermal_native(self) -> bool:
        return self.channels == 1


THERMAL_NATIVE = InputLayout(1, "grey crop, float32 0..255, normalisation folded into the graph")
IMAGENET_RGB = InputLayout(3, "grey replicated to 3 channels, (x/255 - mean)/std per channel")


def fold_grey_normalisation(conv: nn.Conv2d) -> nn.Conv2d:
    """A 1-channel patch embedding equal to `conv` applied to the normalised grey->RGB crop.

    conv(((g/255) - m_k) / s_k for k in RGB) = sum_k W_k/(255 s_k) * g + (b - sum_k W_k m_k/s_k);
    exact because the patch convolution has no padding.
    """
    mean = torch.tensor(IMAGENET_MEAN, dtype=conv.weight.dtype).view(1, 3, 1, 1)
    std = torch.tensor(IMAGENET_STD, dtype=conv.weight.dtype).view(1, 3, 1, 1)
    w = conv.weight.detach()
    folded = nn.Conv2d(1, conv.out_channels, conv.kernel_size, conv.stride)
    with torch.no_grad():
        folded.weight.copy_((w / (255.0 * std)).sum(dim=1, keepdim=True))
        bias = conv.bias.detach() if conv.bias is not None else torch.zeros(conv.out_channels)
        folded.bias.copy_(bias - (w * mean / std).sum(dim=(1, 2, 3)))
    return folded


def with_input_layout(model: FocusTrack, layout: InputLayout) -> FocusTrack:
    """The model taking crops in `layout` (a folded copy for thermal-native)."""
    if not layout.thermal_native:
        return model
    native = copy.deepcopy(model)
    native.backbone.patch_embed.proj = fold_grey_normalisation(model.backbone.patch_embed.proj)
    return native.eval()


def normalise_grey(crop: torch.Tensor, mean: Sequence[float] = IMAGENET_MEAN,
                   std: Sequence[float] = IMAGENET_STD) -> torch.Tensor:
    """[B,1,H,W] 0..255 grey -> [B,3,H,W] normalised per channel: (x/255 - mean)/std, by default
    with the ImageNet constants (the official preprocessing; the manifest's input.mean/std)."""
    mean = torch.tensor(mean, dtype=crop.dtype).view(1, 3, 1, 1)
    std = torch.tensor(std, dtype=crop.dtype).view(1, 3, 1, 1)
    return (crop.expand(-1, 3, -1, -1) / 255.0 - mean) / std


class SraGraph(nn.Module):
    """template, search -> centre logits, size, offset, presence logits, ATM features."""

    def __init__(self, model: FocusTrack) -> None:
        super().__init__()
        self.model = model

    def forward(self, template: torch.Tensor, search: torch.Tensor) -> tuple[torch.Tensor, ...]:
        out = self.model.forward_sra(template, search)
        return (out.centre_logits, out.size_map, out.offset_map, out.presence_logits, *out.atm_features)


class AtmGraph(nn.Module):
    """ATM features -> mask [1,1,g,g] (and optionally the 256x256 upsampled mask)."""

    def __init__(self, model: FocusTrack, full_mask: bool) -> None:
        super().__init__()
        self.model = model
        self.full_mask = full_mask

    def forward(self, *features: torch.Tensor) -> tuple[torch.Tensor, ...]:
        mask, mask_full = self.model.forward_atm(list(features), full_mask=self.full_mask)
        return (mask, mask_full) if mask_full is not None else (mask,)


class MonolithicGraph(nn.Module):
    """The unsplit model with ATM on: the reference the split pair must reproduce."""

    def __init__(self, model: FocusTrack) -> None:
        super().__init__()
        self.model = model

    def forward(self, template: torch.Tensor, search: torch.Tensor) -> tuple[torch.Tensor, ...]:
        out = self.model.forward_sra(template, search)
        mask, _ = self.model.forward_atm(out.atm_features)
        return (score_from_logits(out.centre_logits, mask), out.size_map, out.offset_map,
                out.presence_logits, mask)
