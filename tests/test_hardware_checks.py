"""The model-based check before bench trials (workbench.hardware_checks) against exact algebra.

For linear controllers on an ARX model (Eqs. 3.1-3.2) the spectral radius of the closed loop
is the largest eigenvalue modulus of its state matrix; the check only steps the controller
and must find it.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from workbench.campaign.cases import CampaignCase
from workbench.campaign.runner import bench_loop_checks
from workbench.controllers.pi import PIController, PIParams
from workbench.hardware_checks import WIDE_LIMITS, check_loop, loop_spectral_radius
from workbench.ident.arx import ARXModel
from workbench.reference.catalogue import variant
from workbench.signals import reference

YD1 = reference("yd1").values


def pi_closed_loop_radius(kp: float, kis: float, model: ARXModel) -> float:
    """Exact: states y(k), y(k-1), u(k-1), Σe(k-1); u(k) = -(K_p + K_i T_s) y(k) + K_i T_s Σe
    (zero reference), y(k+1) = -a1 y(k) - a2 y(k-1) + b1 u(k) + b2 u(k-1)."""
    (a1, a2), (b1, b2) = model.a, model.b
    cu = np.array([-(kp + kis), 0.0, 0.0, kis])
    A = np.zeros((4, 4))
    A[0] = np.array([-a1, -a2, b2, 0.0]) + b1 * cu
    A[1, 0] = 1.0
    A[2] = cu
    A[3] = [-1.0, 0.0, 0.0, 1.0]
    return float(max(abs(np.linalg.eigvals(A))))


@pytest.mark.parametrize("discretisation", ["ts", "per_sample"])
def test_spectral_radius_of_the_pi_loop_on_table_3_1_is_the_exact_one(discretisation):
    """ERRATA 4: K_i T_s gives 0.973 (stable); the literal per-sample K_i a pole near -45."""
    model = ARXModel.table_3_1(a2_sign=-1)
    p = PIParams(discretisation=discretisation, anti_windup="none", limits=WIDE_LIMITS)
    rho = loop_spectral_radius(lambda: PIController(p), model, YD1)
    exact = pi_closed_loop_radius(p.kp, p.ki_discrete, model)
    assert rho == pytest.approx(exact, rel=1e-3)
    assert (rho < 1) == (discretisation == "ts")


def test_gain_margin_of_a_proportional_loop_matches_the_pole_crossing():
    """y(k+1) = 0.9 y(k) + 0.1 u(k) with u = 2 e: pole 0.9 - 0.2 g leaves the unit circle
    at g = 9.5 (19.55 dB); with d more samples of delay the poles are the roots of
    z^(d+1) - 0.9 z^d + 0.2, and the delay margin is the last d with all of them inside."""
    model = ARXModel(a=(-0.9,), b=(0.1,))
    p = PIParams(kp=2.0, ki=0.0, limits=WIDE_LIMITS)
    check = check_loop("p", lambda: PIController(p), model, "toy", YD1)
    assert check.stable and check.spectral_radius == pytest.approx(0.7, abs=2e-3)
    assert check.gain_margin_dB == pytest.approx(20 * math.log10(9.5), abs=0.2)
    exact_dm = next(
        d for d in range(1, 30) if max(abs(np.roots([1.0, -0.9] + [0.0] * (d - 1) + [0.2]))) >= 1.0
    )
    assert check.delay_margin_samples == exact_dm - 1
    assert "spectral radius 0.7" in check.line() and "(stable)" in check.line()


def test_a_feedforward_without_feedback_has_the_model_s_own_poles():
    """No feedback: a perturbation of the plant decays with the model's poles alone."""
    model = ARXModel.table_3_1(a2_sign=-1)
    case = CampaignCase("feedforward", "yd1", variant=variant("feedforward"), duration_s=0.5)
    (check,) = bench_loop_checks([case], model, "table_3_1")
    poles = max(abs(np.roots([1.0, *model.a])))
    assert check.spectral_radius == pytest.approx(poles, rel=1e-3)
    assert check.stable and math.isinf(check.gain_margin_dB)


def test_bench_loop_checks_build_each_case_as_its_trial_does():
    model = ARXModel.table_3_1(a2_sign=-1)
    cases = [
        CampaignCase("pi", "yd1", variant=variant("pi"), duration_s=0.5),
        CampaignCase(
            "pi",
            "yd1",
            variant=variant("pi"),
            duration_s=0.5,
            label="unstable",
            options={"discretisation": "per_sample", "anti_windup": "none"},
        ),
    ]
    stable, unstable = bench_loop_checks(cases, model, "table_3_1")
    assert stable.stable and stable.spectral_radius == pytest.approx(0.973, abs=1e-3)
    assert not unstable.stable and unstable.spectral_radius == pytest.approx(45.46, rel=1e-3)
    assert "UNSTABLE" in unstable.line()
