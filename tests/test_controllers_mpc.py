"""MPC of thesis §4.2 (Eqs. 4.1-4.14): analytic step vs a general least-squares solve,
prediction matrices vs the ARX recursion, reference modes (ERRATA 5), limits, validation."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.linalg
from hypothesis import given, settings
from hypothesis import strategies as st

from workbench.controllers.base import CommandLimits, Controller
from workbench.controllers.mpc import MPC, MPCParams
from workbench.controllers.mpc_core import prediction_matrices
from workbench.ident.arx import ARXModel

TABLE_3_1 = ARXModel.table_3_1(a2_sign=-1)  # §4.2.2, ERRATA 2
WIDE = CommandLimits(-1e12, 1e12)


def _reference_matrices(a1, a2, b1, b2, n_p, n3=1.0):
    """H, F of Eq. (4.13) from explicit matrix powers of M, N, Q of Eq. (4.12).

    ``n3`` is N's third entry: 1 for the consistent reading, 0 as printed in (4.12)."""
    M = np.array([[0.0, 1.0, 0.0], [-a2, -a1, b1 + b2], [0.0, 0.0, 1.0]])
    N = np.array([0.0, b1, n3])
    Q = np.array([0.0, 1.0, 0.0])
    H = np.zeros((n_p, n_p))
    F = np.zeros((n_p, 3))
    for j in range(n_p):
        F[j] = Q @ np.linalg.matrix_power(M, j + 1)
        for i in range(j + 1):
            H[j, i] = Q @ np.linalg.matrix_power(M, j - i) @ N
    return H, F


def _arx_predict(a1, a2, b1, b2, x, du):
    """Predictions y(k+1..k+N_p) by running Eq. (4.10) forward from x = [y(k-1), y(k), u(k-1)]."""
    y_prev, y, u_prev = x
    out = []
    u = u_prev
    for d in du:
        u_new = u + d
        y_next = -a1 * y - a2 * y_prev + b1 * u_new + b2 * u
        out.append(y_next)
        y_prev, y, u = y, y_next, u_new
    return np.array(out)


def _models():
    rng = np.random.default_rng(7)
    models = [TABLE_3_1, ARXModel.table_3_1(a2_sign=1)]
    for _ in range(3):
        models.append(
            ARXModel(
                a=(rng.uniform(-1.5, 0.5), rng.uniform(-0.5, 0.5)),
                b=(rng.uniform(0.005, 0.5), rng.uniform(-0.1, 0.1)),
            )
        )
    return models


@pytest.mark.parametrize("n_p", [1, 3, 5])
def test_prediction_matrices_match_powers_and_arx_recursion(n_p):
    """Eq. (4.13) built by the kernel equals the matrix-power definition, and with the
    consistent N = [0, b1, 1]ᵀ, F x + H ΔU equals running the ARX model (4.10) forward."""
    rng = np.random.default_rng(n_p)
    for m in _models():
        a1, a2 = m.a
        b1, b2 = m.b
        for n_form, n3 in (("consistent", 1.0), ("printed", 0.0)):
            H, F = prediction_matrices(a1, a2, b1, b2, n_p, n_form)
            H_ref, F_ref = _reference_matrices(a1, a2, b1, b2, n_p, n3)
            np.testing.assert_allclose(H, H_ref, rtol=1e-12, atol=1e-15)
            np.testing.assert_allclose(F, F_ref, rtol=1e-12, atol=1e-15)
        H, F = prediction_matrices(a1, a2, b1, b2, n_p)
        for _ in range(5):
            x = rng.normal(0, 10, 3)
            du = rng.normal(0, 5, n_p)
            np.testing.assert_allclose(
                F @ x + H @ du, _arx_predict(a1, a2, b1, b2, x, du), rtol=1e-11, atol=1e-11
            )


def test_printed_n_disagrees_with_arx_recursion_beyond_one_step():
    """New finding: N = [0, b1, 0]ᵀ as printed in (4.12) predicts y(k+1) right but not
    y(k+2): it forgets that u(k) = u(k-1) + Δu(k) persists."""
    a1, a2 = TABLE_3_1.a
    b1, b2 = TABLE_3_1.b
    H, F = prediction_matrices(a1, a2, b1, b2, 3, "printed")
    x = np.array([0.0, 0.0, 0.0])
    du = np.array([1.0, 0.0, 0.0])
    exact = _arx_predict(a1, a2, b1, b2, x, du)
    pred = F @ x + H @ du
    assert pred[0] == pytest.approx(exact[0], abs=1e-15)
    # y(k+2) of a unit step in u: b1(1 - a1) + b2 exactly; printed N gives -a1 b1.
    assert exact[1] == pytest.approx(b1 * (1 - a1) + b2, rel=1e-12)
    assert pred[1] == pytest.approx(-a1 * b1, rel=1e-12)


@pytest.mark.parametrize("n_p", [3, 5])
@pytest.mark.parametrize("reference", ["preview", "hold"])
@pytest.mark.parametrize(("n_form", "n3"), [("consistent", 1.0), ("printed", 0.0)])
def test_analytic_step_equals_general_least_squares(n_p, reference, n_form, n3):
    """The applied Δu(k) is the first element of the minimiser of the cost (4.8), solved here
    by scipy.linalg.lstsq on the stacked form [H; √ρ I] ΔU ≈ [Y_d - F x; 0], for random states
    and references (Eq. 4.14)."""
    rng = np.random.default_rng(100 + n_p)
    rho = 0.1
    for m in _models():
        a1, a2 = m.a
        b1, b2 = m.b
        H, F = _reference_matrices(a1, a2, b1, b2, n_p, n3)
        A_ls = np.vstack([H, math.sqrt(rho) * np.eye(n_p)])
        params = MPCParams(
            model=m, n_p=n_p, rho=rho, reference=reference, n_form=n_form, limits=WIDE
        )
        ctrl = MPC(params)
        for _ in range(6):
            y_prev, y = rng.normal(0, 10, 2)
            yd = rng.normal(0, 10, n_p + 1)
            # Put the controller in state x = [y_prev, y, u_prev]: step once with y_prev.
            ctrl.reset()
            u_prev = ctrl.step(y_prev, rng.normal(0, 10, n_p + 1), 0)
            u = ctrl.step(y, yd, 1)
            x = np.array([y_prev, y, u_prev])
            Yd = yd[1:] if reference == "preview" else np.full(n_p, yd[0])
            sol, *_ = scipy.linalg.lstsq(A_ls, np.concatenate([Yd - F @ x, np.zeros(n_p)]))
            du = u - u_prev
            assert abs(du - sol[0]) <= 1e-9 * max(1.0, abs(sol[0]))
            assert ctrl.diagnostics["du_V"] == pytest.approx(du, abs=1e-12)


@pytest.mark.parametrize("n_p", [3, 5])
def test_analytic_step_equals_scipy_minimize(n_p):
    """Same check against scipy.optimize.minimize on the cost (4.1) evaluated by simulating the
    ARX model itself (no H, F at all)."""
    from scipy.optimize import minimize

    rng = np.random.default_rng(3)
    rho = 0.1
    a1, a2 = TABLE_3_1.a
    b1, b2 = TABLE_3_1.b
    ctrl = MPC(MPCParams(n_p=n_p, rho=rho, limits=WIDE))
    for _ in range(3):
        y_prev, y = rng.normal(0, 10, 2)
        yd = rng.normal(0, 10, n_p + 1)
        ctrl.reset()
        u_prev = ctrl.step(y_prev, yd, 0)
        u = ctrl.step(y, yd, 1)
        x = (y_prev, y, u_prev)

        def cost(du, x=x, yd=yd):
            e = _arx_predict(a1, a2, b1, b2, x, du) - yd[1:]
            return float(e @ e + rho * du @ du)

        res = minimize(cost, np.zeros(n_p), method="BFGS", options={"gtol": 1e-12})
        # BFGS stops on the gradient, so compare at its own (looser) accuracy.
        assert u - u_prev == pytest.approx(res.x[0], rel=1e-5, abs=1e-5)


def test_precomputed_gain_is_first_row():
    """K is the first row of (HᵀH + ρI)⁻¹Hᵀ and K_x = FᵀK (Eq. 4.14)."""
    for n_p in (1, 3, 5, 8):
        ctrl = MPC(MPCParams(n_p=n_p))
        K, Kx = ctrl.gain
        H, F = _reference_matrices(*TABLE_3_1.a, *TABLE_3_1.b, n_p)
        row = np.linalg.solve(H.T @ H + 0.1 * np.eye(n_p), H.T)[0]
        np.testing.assert_allclose(K, row, rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(Kx, F.T @ row, rtol=1e-12, atol=1e-14)


def test_defaults_cite_thesis():
    """§4.2.2 defaults: Table 3.1 with a2 = -0.01666, N_p = 3, ρ = 0.1, ω = 1, preview."""
    p = MPCParams()
    assert p.model == TABLE_3_1
    assert p.model.a == (-0.9549, -0.01666)
    assert (p.n_p, p.rho, p.omega, p.reference) == (3, 0.1, 1.0, "preview")
    ctrl = MPC()
    assert isinstance(ctrl, Controller)
    assert ctrl.preview == 3
    assert MPC(MPCParams(reference="hold")).preview == 0


def _closed_loop_error(ctrl, yd, plant=TABLE_3_1):
    a1, a2 = plant.a
    b1, b2 = plant.b
    pad = np.concatenate([yd, np.full(ctrl.preview, yd[-1])])
    y1 = y2 = u1 = u2 = 0.0
    err = np.empty(yd.size)
    for k in range(yd.size):
        y = -a1 * y1 - a2 * y2 + b1 * u1 + b2 * u2
        u = ctrl.step(y, pad[k : k + ctrl.preview + 1], k)
        err[k] = yd[k] - y
        y2, y1, u2, u1 = y1, y, u1, u
    return err


def test_tracks_on_its_own_model_and_preview_beats_hold():
    """On the nominal plant MPC tracks y_d2 (10 Hz) and "preview" (Eq. 4.1 literally) tracks
    better than "hold" (ERRATA 5). Measured: max |e| ≈ 0.21 µm (preview) vs 0.91 µm (hold)."""
    t = np.arange(4000) * 0.0005
    yd = 10 * np.sin(2 * np.pi * 10 * t)
    e_prev = _closed_loop_error(MPC(MPCParams(reference="preview")), yd)[2000:]
    e_hold = _closed_loop_error(MPC(MPCParams(reference="hold")), yd)[2000:]
    assert np.abs(e_prev).max() < np.abs(e_hold).max()
    assert np.abs(e_hold).max() < 10.0  # bounded: smaller than the 10 µm amplitude


def test_prediction_error_zero_on_own_model():
    """pred_err_um = y(k) - ŷ(k|k-1) vanishes when the plant is the model."""
    ctrl = MPC()
    t = np.arange(200) * 0.0005
    a1, a2 = TABLE_3_1.a
    b1, b2 = TABLE_3_1.b
    y1 = y2 = u1 = u2 = 0.0
    yd = 10 * np.sin(2 * np.pi * 10 * t)
    pad = np.concatenate([yd, np.full(3, yd[-1])])
    errs = []
    for k in range(t.size):
        y = -a1 * y1 - a2 * y2 + b1 * u1 + b2 * u2
        u = ctrl.step(y, pad[k : k + 4], k)
        errs.append(ctrl.diagnostics["pred_err_um"])
        y2, y1, u2, u1 = y1, y, u1, u
    assert math.isnan(errs[0])
    assert np.abs(errs[2:]).max() < 1e-12


def test_saturation_keeps_state_at_limit():
    """A far reference saturates; the state holds the applied (clipped) command (no windup)."""
    lim = CommandLimits(-5.0, 5.0)
    ctrl = MPC(MPCParams(limits=lim))
    yd = np.full(4, 100.0)
    us = [ctrl.step(0.0, yd, k) for k in range(20)]
    assert us[-1] == 5.0
    assert ctrl.diagnostics["saturated"] == 1.0
    # The reference drops: the very next command leaves the upper limit.
    u = ctrl.step(0.0, np.full(4, -100.0), 20)
    assert u < 5.0


@settings(max_examples=60, deadline=None)
@given(
    n_p=st.integers(1, 6),
    rho=st.floats(0.0, 10.0),
    reference=st.sampled_from(["preview", "hold"]),
    lo=st.floats(-50.0, 0.0),
    width=st.floats(0.1, 200.0),
    data=st.lists(st.floats(-1e4, 1e4), min_size=10, max_size=40),
)
def test_never_leaves_limits(n_p, rho, reference, lo, width, data):
    lim = CommandLimits(lo, lo + width)
    ctrl = MPC(MPCParams(n_p=n_p, rho=rho, reference=reference, limits=lim))
    arr = np.array(data)
    pad = np.concatenate([arr, np.full(n_p, arr[-1])])
    for k in range(arr.size):
        # y and y_d from the same random list, offset so they differ.
        u = ctrl.step(float(arr[-1 - k]), pad[k : k + n_p + 1], k)
        assert lim.u_min_V <= u <= lim.u_max_V


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"n_p": 0}, "n_p"),
        ({"n_p": 2.5}, "n_p"),
        ({"rho": -0.1}, "rho"),
        ({"rho": math.nan}, "rho"),
        ({"omega": 0.0}, "omega"),
        ({"omega": math.nan}, "omega"),
        ({"reference": "future"}, "reference"),
        ({"n_form": "typeset"}, "n_form"),
        ({"model": ARXModel(a=(-0.9, 0.1, 0.01), b=(0.02, 0.01))}, "model"),
        ({"model": ARXModel(a=(-0.9,), b=(0.02, 0.01))}, "model"),
        ({"model": ARXModel(a=(-0.9, 0.01), b=(0.02, 0.01), nk=2)}, "model"),
        ({"model": "table 3.1"}, "model"),
        ({"limits": (-30, 120)}, "limits"),
    ],
)
def test_bad_parameters_raise_naming_argument(kwargs, name):
    with pytest.raises(ValueError, match=rf"^{name}:"):
        MPCParams(**kwargs)


def test_singular_model_with_zero_rho_raises():
    with pytest.raises(ValueError, match=r"^model:"):
        MPC(MPCParams(model=ARXModel(a=(-0.9, 0.0), b=(0.0, 0.01)), rho=0.0))


def test_bad_step_inputs_raise():
    ctrl = MPC()
    with pytest.raises(ValueError, match=r"^yd_preview_um:"):
        ctrl.step(0.0, np.zeros(2), 0)  # preview = 3 needs 4 samples
    with pytest.raises(ValueError, match=r"^y_um:"):
        ctrl.step(math.nan, np.zeros(4), 0)
    ctrl.reset()
    with pytest.raises(ValueError, match=r"^yd_preview_um:"):
        ctrl.step(0.0, np.array([0.0, math.nan, 0.0, 0.0]), 0)


@pytest.mark.parametrize("reference_mode", ["preview", "hold"])
def test_tracks_y_d1_on_default_rig(reference_mode):
    """Closed loop on the default simulated bench (hw/pft1110-sim.toml) via run_trial: max
    steady-state error under 20 % of the amplitude (Table 6.1 reports 3 % for MPC at 1 Hz)."""
    from workbench.rigs.sim import SimulatedBench
    from workbench.signals import reference, reference_amplitude_um
    from workbench.trial_metrics import trial_metrics
    from workbench.trials import run_trial

    ctrl = MPC(MPCParams(reference=reference_mode))
    res = run_trial(SimulatedBench.from_toml(), ctrl, reference("yd1"))
    assert res.status == "ok", res.reason
    m = trial_metrics(res.trace, reference_amplitude_um("yd1"))
    assert m["max_ss_error_percent"] < 20.0
