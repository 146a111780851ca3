"""System identification from experiment data: excitation, experiments, ARX/OE models,
order selection, validation, recursive (on-line) ARX, the step-response model type of DMC (paper eq 11) and its extraction (paper §4)."""

from .data import IOData
from .braking import braking_experiment
from .dead_band import DeadBand, breakaway_events, dead_band_from_data, estimate_dead_band
from .errors import IdentificationTypeError, IdentificationValueError
from .excitation import prbs, white_noise
from .experiment import ExperimentLog, run_experiment
from .models import PolynomialModel, arx, oe, stabilize
from .step_response import StepResponse
from .recursive import RecursiveARX, RLSSettings, arx_from_step_response
from .margins import SpeedMargins, predictor_errors, speed_margins
from .multivariable import MultivariableIdentification, identify_multivariable
from .multivariable_experiment import MultiIOData, excitation_records, run_multivariable_experiment
from .multivariable_fir import FIRModel, fir_fit
from .pipeline import ExperimentPair, IdentificationResult, identify_plant
from .validation import (
    FIT_MODES,
    OrderRow,
    OrderSelection,
    ResidualTest,
    dmc_prediction_errors,
    fit_percent,
    prediction_margins,
    residual_test,
    select_order,
)

__all__ = [
    "braking_experiment",
    "SpeedMargins",
    "predictor_errors",
    "speed_margins",
    "DeadBand",
    "breakaway_events",
    "dead_band_from_data",
    "estimate_dead_band",
    "dmc_prediction_errors",
    "prediction_margins",
    "FIT_MODES",
    "ExperimentLog",
    "ExperimentPair",
    "FIRModel",
    "MultiIOData",
    "MultivariableIdentification",
    "excitation_records",
    "fir_fit",
    "identify_multivariable",
    "run_multivariable_experiment",
    "IOData",
    "IdentificationResult",
    "IdentificationTypeError",
    "IdentificationValueError",
    "OrderRow",
    "OrderSelection",
    "PolynomialModel",
    "ResidualTest",
    "arx",
    "arx_from_step_response",
    "RecursiveARX",
    "RLSSettings",
    "fit_percent",
    "identify_plant",
    "oe",
    "prbs",
    "residual_test",
    "run_experiment",
    "StepResponse",
    "select_order",
    "stabilize",
    "white_noise",
]
