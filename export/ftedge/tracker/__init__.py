"""The Python reference tracker: the specification the C runtime must match."""
