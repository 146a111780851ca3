"""System identification from experiment data: excitation, experiments, ARX/OE models,
order selection, validation and step-response extraction (paper §4)."""
