"""Helpers for the controller tests: drive the pure model with prescribed inputs."""

from __future__ import annotations

import math

import numpy as np

from fmus.controller.model import FishControllerModel, FishControllerParameters


def synthetic_inputs(n: int, h: float, v_ref: float = 0.4) -> np.ndarray:
    """Plant-like measured signals: joints near a 2 Hz gait with a lag, a fluctuating speed."""
    t = np.arange(n) * h
    w = 2 * math.pi * 2.0
    u = np.zeros((n, len(FishControllerModel.INPUTS)))  # psi, y of a head on the rail: 0
    u[:, 0] = np.where(t < 0.5 * n * h, v_ref, v_ref + 0.1)
    u[:, 1] = 0.3 + 0.05 * np.sin(2 * w * t)
    u[:, 2] = 0.25 * np.sin(w * t - 0.4)
    u[:, 3] = 0.8 * np.sin(w * t - 2.0)
    u[:, 4] = 0.25 * w * np.cos(w * t - 0.4)
    u[:, 5] = 0.8 * w * np.cos(w * t - 2.0)
    return u


def run_model(
    params: FishControllerParameters, u: np.ndarray, h: float, model: FishControllerModel | None = None, k0: int = 0
) -> np.ndarray:
    """Outputs at every step for the input rows ``u`` (outputs(u_k), then step(t_k, h, u_k))."""
    if model is None:
        model = FishControllerModel(params)
        model.initialize(0.0, u[0])
    y = np.empty((len(u), len(FishControllerModel.OUTPUTS)))
    for k, uk in enumerate(u):
        y[k] = model.outputs(uk)
        model.step((k0 + k) * h, h, uk)
    return y
