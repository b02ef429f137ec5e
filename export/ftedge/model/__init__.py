"""PyTorch FocusTrack model (official state-dict layout)."""

from ftedge.model.focustrack import FocusTrack, SraOutputs, build_model

__all__ = ["FocusTrack", "SraOutputs", "build_model"]
