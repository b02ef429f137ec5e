"""ftedge: FocusTrack anti-UAV thermal tracker, from PyTorch checkpoint to edge graphs."""

__version__ = "0.1.0"
