"""SRA's thresholds and factors (the paper's defaults): the one source for the manifest writer
(ftedge.manifest) and the reference tracker's TrackerConfig. No imports, so both can use it.

A frame is "lost" when presence < t_logits and the score map's peak < t_score; then the search
factor grows by step up to max_factor and the Hann window goes off; otherwise the factor goes
back to base_factor with the window on.

What the box does on a lost frame (manifest sra.lost_box): "follow" moves it to the frame's best
response as the official tracker does; "hold" keeps the last box not called lost."""

SRA_DEFAULTS = {"t_logits": 0.8, "t_score": 0.5, "base_factor": 6.0, "step": 1.0, "max_factor": 8.0}

LOST_BOX_MODES = ("follow", "hold")
