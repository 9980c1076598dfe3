"""Calibrate the model to an actuator: samples from bags or CSV, the fit, its report (pure modules),
and the ``calibrate`` tool that collects and fits (docs/calibration.md)."""

from .fit import FitError, FitResult, FittedConstant, ResidualVerdict, Unidentifiable, fit, predict_tips
from .registration import RigidTransform, kabsch
from .samples import CSV_COLUMNS, Sample, SampleError, read_bag, read_csv, samples_from_stream
from .uncertainty import TipUncertainty, tip_uncertainty

__all__ = ["CSV_COLUMNS", "FitError", "FitResult", "FittedConstant", "ResidualVerdict", "RigidTransform", "Sample",
           "SampleError", "TipUncertainty", "Unidentifiable", "fit", "kabsch", "predict_tips", "read_bag",
           "read_csv", "samples_from_stream", "tip_uncertainty"]
