"""Calibration data for int8 quantization: collected by replaying the fp32 tracker."""
