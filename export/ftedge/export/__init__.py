"""Export: a PyTorch checkpoint to the split SRA/ATM ONNX graphs and their manifest, verified
against the model's forward pass (`python -m ftedge.export`)."""
