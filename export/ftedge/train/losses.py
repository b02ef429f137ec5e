"""FocusTrack's training losses: focal loss on the centre heat map, L1 + GIoU on the box,
cross entropy on presence, and focal loss on the ATM mask against box-shaped pseudo masks;
beyond the paper, an optional hinge on negatives' highest centre logit (absent_peak_loss)."""

from __future__ import annotations

import torch

L1_WEIGHT, GIOU_WEIGHT, FOCAL_WEIGHT, CE_WEIGHT, MASK_WEIGHT = 5.0, 2.0, 1.0, 1.0, 1.0


def centre_heatmap(box: torch.Tensor, present: torch.Tensor, grid: int) -> torch.Tensor:
    """Gaussian targets [B,1,g,g] peaking at 1 in the cell holding the box centre."""
    b = box.shape[0]
    idx = (box[:, :2] * grid).floor().clamp(0, grid - 1)  # x, y cell
    size_cells = (box[:, 2:] * grid).clamp(min=1e-3)
    sigma = (size_cells.prod(dim=1).sqrt() / 6).clamp(min=0.5)
    ys, xs = torch.meshgrid(torch.arange(grid, dtype=box.dtype), torch.arange(grid, dtype=box.dtype), indexing="ij")
    d2 = (xs[None] - idx[:, 0, None, None]) ** 2 + (ys[None] - idx[:, 1, None, None]) ** 2
    heat = torch.exp(-d2 / (2 * sigma[:, None, None] ** 2))
    return (heat * present[:, None, None].to(box.dtype)).reshape(b, 1, grid, grid)


def box_mask(box: torch.Tensor, present: torch.Tensor, grid: int) -> torch.Tensor:
    """Rectangular pseudo masks [B,1,g,g]: cells the box overlaps (at least its centre cell)."""
    x1 = ((box[:, 0] - box[:, 2] / 2) * grid).floor()
    x2 = ((box[:, 0] + box[:, 2] / 2) * grid).ceil() - 1
    y1 = ((box[:, 1] - box[:, 3] / 2) * grid).floor()
    y2 = ((box[:, 1] + box[:, 3] / 2) * grid).ceil() - 1
    cells = torch.arange(grid, dtype=box.dtype)
    inside_x = (cells[None] >= x1[:, None]) & (cells[None] <= x2[:, None])
    inside_y = (cells[None] >= y1[:, None]) & (cells[None] <= y2[:, None])
    mask = (inside_y[:, :, None] & inside_x[:, None, :]).to(box.dtype)
    mask = torch.maximum(mask, (centre_heatmap(box, present, grid)[:, 0] == 1).to(box.dtype))
    return (mask * present[:, None, None].to(box.dtype)).unsqueeze(1)


def heatmap_focal_loss(pred: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """CornerNet focal loss on probabilities; positives are the cells where target == 1."""
    pred, target = pred.float(), target.float()
    pos = target.eq(1).to(pred.dtype)
    neg = 1 - pos
    pos_loss = torch.log(pred) * (1 - pred) ** 2 * pos
    neg_loss = torch.log(1 - pred) * pred**2 * (1 - target) ** 4 * neg
    return -(pos_loss.sum() + neg_loss.sum()) / pos.sum().clamp(min=1)


def binary_focal_loss(pred: torch.Tensor, target: torch.Tensor, alpha: float = 0.25, gamma: float = 2.0) -> torch.Tensor:
    pred, target = pred.float().clamp(1e-6, 1 - 1e-6), target.float()
    # BCE written out: F.binary_cross_entropy refuses to run under CUDA autocast.
    ce = -(target * torch.log(pred) + (1 - target) * torch.log(1 - pred))
    p_t = pred * target + (1 - pred) * (1 - target)
    a_t = alpha * target + (1 - alpha) * (1 - target)
    return (a_t * (1 - p_t) ** gamma * ce).sum() / target.sum().clamp(min=1)


def cxcywh_to_xyxy(b: torch.Tensor) -> torch.Tensor:
    return torch.cat([b[:, :2] - b[:, 2:] / 2, b[:, :2] + b[:, 2:] / 2], dim=1)


def giou_loss(pred: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    p, t = cxcywh_to_xyxy(pred), cxcywh_to_xyxy(target)
    inter_wh = (torch.min(p[:, 2:], t[:, 2:]) - torch.max(p[:, :2], t[:, :2])).clamp(min=0)
    inter = inter_wh.prod(dim=1)
    area_p, area_t = (p[:, 2:] - p[:, :2]).prod(dim=1), (t[:, 2:] - t[:, :2]).prod(dim=1)
    union = area_p + area_t - inter
    iou = inter / union.clamp(min=1e-7)
    hull = (torch.max(p[:, 2:], t[:, 2:]) - torch.min(p[:, :2], t[:, :2])).clamp(min=0).prod(dim=1)
    giou = iou - (hull - union) / hull.clamp(min=1e-7)
    return (1 - giou).mean()


def box_at_gt_centre(size_map: torch.Tensor, offset_map: torch.Tensor, box: torch.Tensor) -> torch.Tensor:
    """Predicted (cx, cy, w, h) read at the ground-truth centre cell (OSTrack's training rule)."""
    grid = size_map.shape[-1]
    idx = (box[:, :2] * grid).floor().clamp(0, grid - 1).long()
    flat = idx[:, 1] * grid + idx[:, 0]
    gather = flat[:, None, None].expand(-1, 2, 1)
    size = size_map.flatten(2).gather(2, gather).squeeze(-1)
    offset = offset_map.flatten(2).gather(2, gather).squeeze(-1)
    return torch.cat([(idx.to(box.dtype) + offset) / grid, size], dim=1)


def absent_peak_loss(centre_logits: torch.Tensor, present: torch.Tensor, margin: float) -> torch.Tensor:
    """Mean over negative samples of max(0, highest centre logit + margin).

    SRA calls a target lost only when the score map's peak is below 0.5 as well, and
    sigmoid(logit x mask) < 0.5 exactly when the logit is negative (the mask lies in (0, 1)):
    one positive logit anywhere keeps an absent target "present". The focal loss weights a
    background cell by p^2, weakly near 0.5; this term pushes the one cell that decides.
    """
    negative = ~present
    if not negative.any():
        return centre_logits.sum() * 0  # zero with a gradient path (DistributedDataParallel)
    peak = centre_logits[negative].float().flatten(1).max(dim=1).values
    return torch.relu(peak + margin).mean()
