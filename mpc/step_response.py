"""Alias of :mod:`identification.step_response`: the step-response model type belongs with the
models (identification), and ``from mpc.step_response import StepResponse`` keeps working."""

from identification.step_response import StepResponse

__all__ = ["StepResponse"]
