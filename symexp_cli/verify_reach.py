"""TEMPORARY shim until the verifier's own reach arithmetic lands (issue 13): delegates to ``models``."""

import numpy as np

from .models import MODELS


def reach_box(model_name, lo, hi, u, tau, disturbance):
    return MODELS[model_name]().reach_box(lo, hi, u, tau, disturbance, "interval")


def sweep_box(model_name, lo, hi, u, tau, disturbance):
    rlo, rhi = reach_box(model_name, lo, hi, u, tau, disturbance)
    return np.minimum(np.atleast_2d(lo), rlo), np.maximum(np.atleast_2d(hi), rhi)
