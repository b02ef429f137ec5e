"""CPU training of compact FocusTrack models on synthetic sequences."""
