"""Adaptive MPC of thesis §4.3 (RLS Eqs. 4.20-4.22 + MPC Eq. 4.14 rebuilt every sample):
the in-loop RLS is exact RLS, converges under persistent excitation, the gain is the MPC gain
of the current estimate, the degenerate-estimate guard, limits and validation."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from workbench.controllers.ampc import AMPC, AMPCParams
from workbench.controllers.base import CommandLimits, Controller
from workbench.controllers.mpc import MPC, MPCParams
from workbench.ident.arx import ARXModel
from workbench.ident.rls import RLS

PLANT = ARXModel.table_3_1(a2_sign=-1)  # ERRATA 2
THETA_TRUE = np.array([-PLANT.a[0], -PLANT.a[1], PLANT.b[0], PLANT.b[1]])


def _loop(ctrl, yd, plant=PLANT):
    """Closed loop on an ARX plant; returns y, u and the estimates after each step."""
    a1, a2 = plant.a
    b1, b2 = plant.b
    pad = np.concatenate([yd, np.full(ctrl.preview, yd[-1])])
    y1 = y2 = u1 = u2 = 0.0
    n = yd.size
    ys, us = np.empty(n), np.empty(n)
    th = np.empty((n, 4))
    for k in range(n):
        y = -a1 * y1 - a2 * y2 + b1 * u1 + b2 * u2
        u = ctrl.step(y, pad[k : k + ctrl.preview + 1], k)
        ys[k], us[k] = y, u
        th[k] = ctrl.theta_hat
        y2, y1, u2, u1 = y1, y, u1, u
    return ys, us, th


def _regressors(ys, us):
    """φ(k) = [y(k-1), y(k-2), u(k-1), u(k-2)] and y(k) for k = 2..n-1 (Eq. 4.22)."""
    Phi = np.column_stack([ys[1:-1], ys[:-2], us[1:-1], us[:-2]])
    return Phi, ys[2:]


def test_defaults_cite_thesis():
    p = AMPCParams()
    assert p.theta0 == (0.2, 0.2, 0.2, 0.2)  # §4.3.2
    assert p.p0 == 0.1  # §4.3.2, P(-1) = 0.1 I
    assert (p.n_p, p.rho, p.omega, p.forgetting) == (3, 0.1, 1.0, 1.0)
    c = AMPC()
    assert isinstance(c, Controller)
    assert (c.name, c.preview) == ("ampc", 3)
    assert AMPC(AMPCParams(n_p=5)).name == "ampc" and AMPC(AMPCParams(n_p=5)).n_p == 5
    np.testing.assert_array_equal(c.P, 0.1 * np.eye(4))
    d = c.diagnostics
    for key in ("est_a1", "est_a2", "est_b1", "est_b2", "pred_err_um"):
        assert key in d
    assert (d["est_a1"], d["est_b1"]) == (-0.2, 0.2)


@pytest.mark.parametrize("n_p", [3, 5])
def test_in_loop_rls_is_exact_rls(n_p):
    """The kernel's θ̂ equals helper B's RLS stepped on the recorded closed-loop data (same
    kernel: bitwise), and the batch regularised least-squares closed form
    θ̂ = (P0⁻¹ + Σφφᵀ)⁻¹(P0⁻¹θ0 + Σφy) of RLS with λ = 1 (exact algebra)."""
    t = np.arange(3000) * 0.0005
    yd = 10 * np.sin(2 * np.pi * t) + 2 * np.sin(2 * np.pi * 37 * t)
    ctrl = AMPC(AMPCParams(n_p=n_p))
    ys, us, th = _loop(ctrl, yd)
    # The guard may reject a few early estimates for control (b̂1 dips below 0 around
    # k ≈ 13-37 from θ̂(0) = 0.2); it never alters the RLS recursion itself.
    assert ctrl.diagnostics["rls_updated"] == 1.0
    Phi, y = _regressors(ys, us)
    rls = RLS.thesis_ampc()
    for phi, yk in zip(Phi, y, strict=True):
        rls.update(phi, yk)
    np.testing.assert_array_equal(th[-1], rls.theta_hat)
    np.testing.assert_array_equal(ctrl.P, rls.P)
    theta0 = np.full(4, 0.2)
    R = np.eye(4) / 0.1 + Phi.T @ Phi
    batch = np.linalg.solve(R, theta0 / 0.1 + Phi.T @ y)
    np.testing.assert_allclose(th[-1], batch, rtol=1e-9, atol=1e-9)
    # No update before two past samples exist.
    np.testing.assert_array_equal(th[0], theta0)
    np.testing.assert_array_equal(th[1], theta0)
    assert not np.array_equal(th[2], theta0)


@pytest.mark.parametrize("n_p", [3, 5])
def test_rls_converges_with_persistent_excitation(n_p):
    """θ̂ → θ on the noise-free Table 3.1 plant under a white-noise reference (persistently
    exciting). RLS with λ = 1 is ridge regression towards θ0 with weight P0⁻¹, so the error is
    bounded by ‖θ̂ - θ‖ <= ‖P0⁻¹‖ ‖θ0 - θ‖ / λ_min(Σφφᵀ); with P0 = 1e6 I that bound is
    checked against the data and required below 1e-4."""
    rng = np.random.default_rng(20261214)
    yd = rng.uniform(-10.0, 10.0, 4000)
    p0 = 1e6
    ctrl = AMPC(AMPCParams(n_p=n_p, p0=p0))
    ys, us, th = _loop(ctrl, yd)
    Phi, _ = _regressors(ys, us)
    lam_min = np.linalg.eigvalsh(Phi.T @ Phi)[0]
    bound = (1.0 / p0) * np.linalg.norm(np.full(4, 0.2) - THETA_TRUE) / lam_min
    assert bound < 1e-4
    err = np.linalg.norm(th[-1] - THETA_TRUE)
    assert err <= bound * (1 + 1e-6) + 1e-10
    assert abs(ctrl.diagnostics["pred_err_um"]) < 1e-6


def test_thesis_p0_converges_slowly():
    """With the thesis's P0 = 0.1 I the same excitation leaves θ̂ far from θ after 2 s (the
    ridge weight 10 dominates the weakly excited directions): documented, not a defect."""
    rng = np.random.default_rng(20261214)
    yd = rng.uniform(-10.0, 10.0, 4000)
    _, _, th = _loop(AMPC(), yd)
    assert np.abs(th[-1] - THETA_TRUE).max() > 0.1


def test_gain_is_mpc_gain_of_current_estimate():
    """After each accepted update the AMPC applies the MPC (Eq. 4.14) of ARX(θ̂(k))."""
    ctrl = AMPC(AMPCParams(n_p=5))
    t = np.arange(500) * 0.0005
    _loop(ctrl, 10 * np.sin(2 * np.pi * 10 * t))
    assert ctrl.diagnostics["degenerate"] == 0.0
    model = ARXModel.from_theta(ctrl.theta_hat)
    K_ref, Kx_ref = MPC(MPCParams(model=model, n_p=5)).gain
    K, Kx = ctrl.gain
    np.testing.assert_allclose(K, K_ref, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(Kx, Kx_ref, rtol=1e-12, atol=1e-15)


@pytest.mark.parametrize("n_p", [3, 5])
def test_tracks_y_d1_on_arx_plant(n_p):
    """With the thesis settings AMPC tracks y_d1 (1 Hz) on the Table 3.1 plant to under 1 % of
    the 10 µm amplitude in the second half (§4.3.2.1 reports 0.4 % on the bench)."""
    t = np.arange(10000) * 0.0005
    yd = 10 * np.sin(2 * np.pi * t)
    ys, us, _ = _loop(AMPC(AMPCParams(n_p=n_p)), yd)
    assert np.abs(yd - ys)[5000:].max() < 0.1


def test_degenerate_estimate_guard():
    """A plant of the opposite sign drives b̂1 below b1_min: those estimates are rejected, the
    last accepted gain is kept, commands stay finite and inside the limits."""
    plant = ARXModel(a=PLANT.a, b=(-PLANT.b[0], -PLANT.b[1]))
    ctrl = AMPC()
    t = np.arange(2000) * 0.0005
    yd = 10 * np.sin(2 * np.pi * 10 * t)
    pad = np.concatenate([yd, np.full(3, yd[-1])])
    a1, a2 = plant.a
    b1, b2 = plant.b
    y1 = y2 = u1 = u2 = 0.0
    seen = 0
    for k in range(yd.size):
        y = -a1 * y1 - a2 * y2 + b1 * u1 + b2 * u2
        K_before, _ = ctrl.gain
        u = ctrl.step(y, pad[k : k + 4], k)
        d = ctrl.diagnostics
        assert math.isfinite(u) and -30.0 <= u <= 120.0
        if d["degenerate"] == 1.0:
            seen += 1
            assert d["est_b1"] < 1e-6
            np.testing.assert_array_equal(ctrl.gain[0], K_before)
        y2, y1, u2, u1 = y1, y, u1, u
    assert seen > 0
    assert ctrl.diagnostics["n_degenerate"] == seen


def test_degenerate_theta0_raises():
    with pytest.raises(ValueError, match=r"^theta0:"):
        AMPC(AMPCParams(theta0=(0.2, 0.2, 0.0, 0.2), rho=0.0))
    with pytest.raises(ValueError, match=r"^theta0:"):
        AMPC(AMPCParams(theta0=(0.2, 0.2, -0.1, 0.2)))
    # Without the sign check a zero b1 is usable when rho > 0 (HᵀH + ρI is positive definite).
    AMPC(AMPCParams(theta0=(0.2, 0.2, 0.0, 0.2), b1_min_um_per_V=None))


def test_reset_restores_initial_state():
    ctrl = AMPC()
    t = np.arange(300) * 0.0005
    _loop(ctrl, 10 * np.sin(2 * np.pi * 10 * t))
    K0, _ = AMPC().gain
    ctrl.reset()
    np.testing.assert_array_equal(ctrl.theta_hat, np.full(4, 0.2))
    np.testing.assert_array_equal(ctrl.P, 0.1 * np.eye(4))
    np.testing.assert_array_equal(ctrl.gain[0], K0)
    assert math.isnan(ctrl.diagnostics["pred_err_um"])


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
    ctrl = AMPC(AMPCParams(n_p=n_p, rho=rho, reference=reference, limits=lim))
    arr = np.array(data)
    pad = np.concatenate([arr, np.full(n_p, arr[-1])])
    for k in range(arr.size):
        u = ctrl.step(float(arr[-1 - k]), pad[k : k + n_p + 1], k)
        assert lim.u_min_V <= u <= lim.u_max_V


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"n_p": 0}, "n_p"),
        ({"rho": -1.0}, "rho"),
        ({"rho": math.nan}, "rho"),
        ({"omega": math.nan}, "omega"),
        ({"reference": "x"}, "reference"),
        ({"n_form": "x"}, "n_form"),
        ({"theta0": (0.2, 0.2, 0.2)}, "theta0"),
        ({"theta0": (0.2, math.nan, 0.2, 0.2)}, "theta0"),
        ({"p0": 0.0}, "p0"),
        ({"p0": math.nan}, "p0"),
        ({"forgetting": 0.0}, "forgetting"),
        ({"forgetting": 1.5}, "forgetting"),
        ({"b1_min_um_per_V": math.nan}, "b1_min_um_per_V"),
        ({"limits": "default"}, "limits"),
        ({"b1_guard": "clip"}, "b1_guard"),
        ({"b1_guard": "project", "b1_min_um_per_V": None}, "b1_guard"),
        ({"forgetting": "table_5_2"}, "forgetting"),
    ],
)
def test_bad_parameters_raise_naming_argument(kwargs, name):
    with pytest.raises(ValueError, match=rf"^{name}:"):
        AMPCParams(**kwargs)


def test_bad_step_inputs_raise():
    ctrl = AMPC()
    with pytest.raises(ValueError, match=r"^yd_preview_um:"):
        ctrl.step(0.0, np.zeros(3), 0)
    with pytest.raises(ValueError, match=r"^y_um:"):
        ctrl.step(math.inf, np.zeros(4), 0)
    with pytest.raises(ValueError, match=r"^yd_preview_um:"):
        ctrl.step(0.0, np.array([0.0, 0.0, math.nan, 0.0]), 0)


@pytest.mark.parametrize("n_p", [3, 5])
def test_tracks_y_d1_on_default_rig(n_p):
    """Closed loop on the default simulated bench (hw/pft1110-sim.toml) via run_trial: max
    steady-state error under 20 % of the amplitude (§4.3.2.1 reports 0.4 % at 1 Hz); the
    estimates are recorded as est_* trace columns."""
    from workbench.rigs.sim import SimulatedBench
    from workbench.signals import reference, reference_amplitude_um
    from workbench.trial_metrics import trial_metrics
    from workbench.trials import run_trial

    res = run_trial(SimulatedBench.from_toml(), AMPC(AMPCParams(n_p=n_p)), reference("yd1"))
    assert res.status == "ok", res.reason
    for col in ("est_a1", "est_a2", "est_b1", "est_b2", "est_pred_err_um"):
        assert col in res.trace.columns
    m = trial_metrics(res.trace, reference_amplitude_um("yd1"))
    assert m["max_ss_error_percent"] < 20.0


def _wrong_sign_loop(ctrl, n=2000):
    """The opposite-sign plant of test_degenerate_estimate_guard; per-step diagnostics."""
    plant = ARXModel(a=PLANT.a, b=(-PLANT.b[0], -PLANT.b[1]))
    t = np.arange(n) * 0.0005
    yd = 10 * np.sin(2 * np.pi * 10 * t)
    pad = np.concatenate([yd, np.full(ctrl.preview, yd[-1])])
    a1, a2 = plant.a
    b1, b2 = plant.b
    y1 = y2 = u1 = u2 = 0.0
    rows = []
    for k in range(n):
        y = -a1 * y1 - a2 * y2 + b1 * u1 + b2 * u2
        u = ctrl.step(y, pad[k : k + ctrl.preview + 1], k)
        assert math.isfinite(u) and -30.0 <= u <= 120.0
        rows.append(dict(ctrl.diagnostics))
        y2, y1, u2, u1 = y1, y, u1, u
    return rows


def test_projection_replaces_the_freeze_by_the_bound():
    """b1_guard = "project": an estimate with b̂1 < b1_min is moved onto b̂1 = b1_min and
    used (accepted, marked projected); the freeze rejects the same steps."""
    frozen = _wrong_sign_loop(AMPC(AMPCParams(b1_guard="freeze")))
    projected = _wrong_sign_loop(AMPC(AMPCParams(b1_guard="project")))
    n_frozen = sum(r["degenerate"] for r in frozen)
    n_proj = sum(r["projected"] for r in projected)
    assert n_frozen > 0 and n_proj > 0
    assert all(r["projected"] == 0.0 for r in frozen)
    for r in projected:
        if r["projected"] == 1.0:
            assert r["est_b1"] == 1e-6 and r["degenerate"] == 0.0
        assert r["est_b1"] >= 1e-6 or r["rls_updated"] == 0.0


def test_projection_is_inactive_while_b1_is_inside_the_bound():
    """On the Table 3.1 plant b̂1 stays positive after the start-up: freeze and project
    give identical commands wherever neither guard acted."""
    t = np.arange(3000) * 0.0005
    yd = 10 * np.sin(2 * np.pi * 1 * t)
    y_f, u_f, _ = _loop(AMPC(AMPCParams(b1_guard="freeze")), yd)
    ctrl = AMPC(AMPCParams(b1_guard="project"))
    y_p, u_p, th = _loop(ctrl, yd)
    first = int(np.argmax(th[:, 2] < 1e-6)) if (th[:, 2] < 1e-6).any() else len(yd)
    np.testing.assert_array_equal(u_f[:first], u_p[:first])


def test_forgetting_from_table_5_1_is_read_from_the_catalogue():
    from workbench.reference.catalogue import table_5_1_forgetting

    p = AMPCParams(forgetting="table_5_1")
    assert p.forgetting == table_5_1_forgetting()[0] < 1.0
    assert AMPC(p).describe()["forgetting"] == p.forgetting


def test_forgetting_is_exact_rls_with_forgetting():
    """With λ < 1 the in-loop estimate is the standard RLS with forgetting on the same data."""
    lam = 0.99
    t = np.arange(400) * 0.0005
    yd = 10 * np.sin(2 * np.pi * 10 * t)
    ys, us, th = _loop(AMPC(AMPCParams(forgetting=lam)), yd)
    Phi, y = _regressors(ys, us)
    rls = RLS(theta0=np.full(4, 0.2), P0=0.1 * np.eye(4), forgetting=lam)
    for k in range(Phi.shape[0]):
        rls.update(Phi[k], y[k])
        np.testing.assert_allclose(th[k + 2], rls.theta_hat, rtol=1e-12, atol=1e-12)
