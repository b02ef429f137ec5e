"""Layer-selection initialisation of a shallower student from a teacher of the same width
(the CompressTracker recipe: the student's block i starts as the teacher's block layers[i]).

Everything outside the backbone blocks (patch embedding, position tables, final norm, box
head, ATM, presence head) is copied by name; the shapes must match, so the two models must
share embed_dim, heads and head widths. Default selection: evenly spaced teacher blocks that
end on the teacher's last one (for 12 -> 4: 2, 5, 8, 11), so the final norm and the heads see
features of the depth they were trained on.
"""

from __future__ import annotations

import re

import torch

from ftedge.model.checkpoint import CheckpointError
from ftedge.model.focustrack import FocusTrack

_BLOCK = re.compile(r"^backbone\.blocks\.(\d+)\.(.*)$")


def default_layers(teacher_depth: int, student_depth: int) -> list[int]:
    step = teacher_depth / student_depth
    return [round((i + 1) * step) - 1 for i in range(student_depth)]


def select_layers(teacher: dict[str, torch.Tensor], student: FocusTrack, layers: list[int] | None = None) -> list[int]:
    """Load `teacher` (a state dict) into `student` with block selection; returns the layers used."""
    teacher_depth = 1 + max(int(m.group(1)) for k in teacher if (m := _BLOCK.match(k)))
    depth = student.cfg.depth
    layers = layers if layers is not None else default_layers(teacher_depth, depth)
    if len(layers) != depth or not all(0 <= i < teacher_depth for i in layers):
        raise CheckpointError(f"--init-layers {','.join(map(str, layers))}: give {depth} block indices "
                              f"in 0..{teacher_depth - 1} (the student has {depth} blocks)")
    state = {k: v for k, v in teacher.items() if not _BLOCK.match(k)}
    for i, src in enumerate(layers):
        prefix = f"backbone.blocks.{src}."
        state.update({f"backbone.blocks.{i}.{k[len(prefix):]}": v for k, v in teacher.items() if k.startswith(prefix)})
    want = student.state_dict()
    bad = [k for k in want if k not in state or state[k].shape != want[k].shape]
    if bad or set(state) - set(want):
        raise CheckpointError(f"layer selection needs a teacher of the same width: {len(bad)} tensors differ "
                              f"(first: {bad[:3]})")
    student.load_state_dict(state, strict=True)
    return layers
