"""Stage: the thesis's model-only simulations (Fig. 5.1 loop, §5.4 MRAC simulation)."""

from __future__ import annotations

import numpy as np
import pandas as pd

from workbench.frames import TRACE_UNITS, with_units


def _figure_5_1(n: int) -> pd.DataFrame:
    from workbench.hysteresis.bouc_wen import PseudoBoucWenParams, figure_5_1_input, pseudo_bouc_wen

    p = PseudoBoucWenParams.figure_5_1()
    u = figure_5_1_input(n)
    y = pseudo_bouc_wen(p, u)
    df = pd.DataFrame({"k": np.arange(n), "t_s": np.arange(n) * p.dt_s, "u_V": u, "y_um": y})
    return with_units(
        df,
        {"k": "-", "t_s": "s", "u_V": "V", "y_um": "um"},
        alpha=p.alpha,
        beta=p.beta,
        gamma=p.gamma,
        lam=p.lam,
        vartheta=p.vartheta,
        dt_s=p.dt_s,
        source="Fig. 5.1, Eq. (5.10)",
    )


def _section_5_4(n: int, y0_um: float, gain: float, projection: str = "thesis") -> pd.DataFrame:
    from workbench.controllers.base import CommandLimits
    from workbench.controllers.mrac import (
        SECTION_5_4_PLANT,
        MRACController,
        lyapunov_5_25,
        section_5_4_reference,
        section_5_4_settings,
    )
    from workbench.hysteresis.bouc_wen import PseudoBoucWenParams, PseudoBoucWenStepper
    from workbench.rigs.model_rig import ModelRig
    from workbench.signals import Signal
    from workbench.trials import run_trial

    plant = PseudoBoucWenParams.section_5_4()
    settings = section_5_4_settings(
        gain=gain, limits=CommandLimits(-1e9, 1e9), projection=projection
    )
    rig = ModelRig(
        PseudoBoucWenStepper(plant, y0=y0_um),
        dt_s=plant.dt_s,
        y0_um=y0_um,
        name="pseudo Bouc-Wen (5.10), §5.4 parameters",
    )
    ctrl = MRACController(settings)
    t = np.arange(n) * plant.dt_s
    ref = Signal(name="yd", t_s=t, values=section_5_4_reference(n), unit="um", label="sec5_4")
    res = run_trial(rig, ctrl, ref, stop_on_saturation_s=1e9)
    if not res.ok:
        raise ValueError(f"simulate: the §5.4 simulation did not complete: {res.reason}")
    df = res.trace.drop(columns=["compute_ns"])
    # L(k) of Eq. (5.25); Lemma 1: the same run with the orthogonal projection beside it.
    est = (df.est_alpha, df.est_beta, df.est_gamma)
    df[f"lyapunov_{projection}"] = lyapunov_5_25(*est, SECTION_5_4_PLANT)
    if projection == "thesis":
        ortho = _section_5_4(n, y0_um, gain, "orthogonal")
        df["lyapunov_orthogonal"] = ortho["lyapunov_orthogonal"].to_numpy()
    return with_units(
        df,
        TRACE_UNITS | dict.fromkeys(("lyapunov_thesis", "lyapunov_orthogonal"), "Eq. (5.25)"),
        alpha=plant.alpha,
        beta=plant.beta,
        gamma=plant.gamma,
        gain=gain,
        y0_um=y0_um,
        source="§5.4, Fig. 5.3",
    )


def simulate(inputs: dict, params: dict, ctx) -> dict[str, pd.DataFrame]:
    """The pseudo Bouc-Wen loop of Fig. 5.1 and the MRAC simulation of §5.4 (Fig. 5.3).

    Parameters: ``fig_5_1_samples``; ``sec_5_4_samples``, ``sec_5_4_y0_um`` (§5.4: 1.2),
    ``sec_5_4_gain`` (Γ, not printed: ERRATA 6). The §5.4 frame also holds the Lyapunov
    function (5.25) of its run (``lyapunov_thesis``, the printed projection 5.24b) and of the
    same run with Lemma 1's orthogonal projection (``lyapunov_orthogonal``).
    """
    return {
        "bouc_wen_loop": _figure_5_1(int(params["fig_5_1_samples"])),
        "mrac_simulation": _section_5_4(
            int(params["sec_5_4_samples"]),
            float(params["sec_5_4_y0_um"]),
            float(params["sec_5_4_gain"]),
        ),
    }
