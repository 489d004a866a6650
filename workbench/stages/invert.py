"""Stage 3, invert: the inverse PI tables (Eqs. 2.1–2.4; ERRATA 1)."""

from __future__ import annotations

import pandas as pd

from workbench.artifact_models import pi_model_from_frame
from workbench.frames import with_units


def invert(inputs: dict, params: dict, ctx) -> dict[str, pd.DataFrame]:
    """Invert the identified PI model by Eqs. (2.2)–(2.4), and set Table 2.1's inverse by the
    same equations beside Table 2.2 as printed (ERRATA 1: they disagree; the equations are
    right, the printed table is kept as the "thesis as printed" option).

    Parameter ``printed_sign`` (−1 or +1): the sign given to the printed magnitudes.
    """
    from workbench.hysteresis.inverse import compare_to_printed, inverse_table

    ident = pi_model_from_frame(inputs["pi_model"])
    inv = inverse_table(ident)
    a_hat = float(inv.attrs["A_hat"])
    inv = inv.rename(columns={"r_hat": "r_hat_um", "mu_hat": "mu_hat_V_per_um"})
    with_units(
        inv,
        {"r_hat_um": "um", "mu_hat_V_per_um": "V/um"},
        A_hat_V_per_um=a_hat,
        source="identified PI model, Eqs. (2.2)-(2.4)",
    )
    cmp = compare_to_printed(None, sign=int(params["printed_sign"]))
    attrs = {k: float(v) if isinstance(v, int | float) else v for k, v in cmp.attrs.items()}
    cmp.attrs.clear()
    with_units(
        cmp,
        {
            c: (
                "um"
                if c.startswith("r_hat") and "agrees" not in c
                else "V/um"
                if c.startswith("mu_hat") and "agrees" not in c
                else "-"
            )
            for c in cmp.columns
            if c != "i"
        },
        **attrs,
    )
    return {"inverse_pi": inv, "inverse_table_2_2": cmp}
