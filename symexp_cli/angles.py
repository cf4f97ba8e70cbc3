"""Headings: radians wrapped to ``[-pi, pi)``, the package's angle convention (``symexp_cli``)."""

from __future__ import annotations

import math

import numpy as np


def wrap_angle(theta):
    """Wrap radians to ``[-pi, pi)``."""
    return (np.asarray(theta) + math.pi) % (2 * math.pi) - math.pi
