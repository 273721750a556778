"""Course keeping for a free head (not in the paper): off by default, a per-beat bias of joint 1's rest angle."""

from __future__ import annotations

import numpy as np

from fmus.controller.model import FishControllerModel, FishControllerParameters

from .helpers import run_model, synthetic_inputs

H = 1e-3
REST1 = [p.name for p in FishControllerModel.OUTPUTS].index("theta10_rest")
REST2 = [p.name for p in FishControllerModel.OUTPUTS].index("theta21_rest")
PSI, Y = (FishControllerModel.input_index(n) for n in ("psi", "y"))


def test_off_by_default_the_heading_inputs_change_nothing():
    u = synthetic_inputs(800, H)
    moved = u.copy()
    moved[:, PSI] = 0.3 * np.sin(np.arange(len(u)) * H)
    moved[:, Y] = 0.2
    p = FishControllerParameters()
    np.testing.assert_array_equal(run_model(p, moved, H), run_model(p, u, H))


def test_a_heading_error_biases_both_rest_angles_once_per_beat_toward_the_course():
    """A constant heading error psi + theta10 - psi_ref: from the end of the first whole beat the rest angles
    ramp over one beat to K (error), clamped, in the direction that turns the body back (positive for a fish
    turned left), and stay there; psi_ref follows the lateral offset."""
    u = synthetic_inputs(2000, H)
    p0 = FishControllerParameters(open_loop_frequency=2.0, open_loop_amplitude=1.0)
    base = run_model(p0, u, H)
    turned = u.copy()
    turned[:, PSI] = 0.05 - turned[:, 2]  # the body's heading psi + theta10 = 0.05 rad throughout
    p = FishControllerParameters(open_loop_frequency=2.0, open_loop_amplitude=1.0, K_heading=1.5)
    bias = run_model(p, turned, H)[:, REST1] - base[:, REST1]
    tail = run_model(p, turned, H)[:, REST2] - base[:, REST2]
    first_beat = int(round(0.5 / H))  # 2 Hz: the first beat ends at 0.5 s; the ramp takes the next one
    ramp = np.arange(first_beat, 2 * first_beat) * H - 0.5
    done = 2 * first_beat + 2
    np.testing.assert_allclose(bias[: first_beat - 1], 0.0, atol=1e-15)
    np.testing.assert_allclose(bias[first_beat + 2 : 2 * first_beat - 2], 1.5 * 0.05 * ramp[2:-2] / 0.5, rtol=1e-6)
    np.testing.assert_allclose(bias[done:], 1.5 * 0.05, rtol=1e-9)
    np.testing.assert_allclose(tail[done:], 1.5 * 0.05, rtol=1e-9)  # heading_tail_share 1
    clamped = FishControllerParameters(open_loop_frequency=2.0, open_loop_amplitude=1.0, K_heading=100.0)
    big = run_model(clamped, turned, H)[:, REST1] - base[:, REST1]
    np.testing.assert_allclose(big[done:], 0.3, rtol=1e-9)  # heading_bias_max
    # to the left of the line y_ref = 0 by 0.1 m: psi_ref = -K_lateral 0.1, so the error is 0.05 + 0.1
    left = turned.copy()
    left[:, Y] = 0.1
    lat = FishControllerParameters(open_loop_frequency=2.0, open_loop_amplitude=1.0, K_heading=1.5, K_lateral=1.0)
    b = run_model(lat, left, H)[:, REST1] - base[:, REST1]
    np.testing.assert_allclose(b[done:], 1.5 * 0.15, rtol=1e-9)
