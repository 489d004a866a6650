"""System identification (thesis §2.2, §3.2, §4.3.1, Appendix A).

- :mod:`.arx` -- ARX model (Eqs. 3.1-3.2); :mod:`.arx_fit` -- least squares (Eqs. 3.2-3.5)
  and validation; :mod:`.arx_output_error` -- the output-error refinement (ERRATA 3);
- :mod:`.rls` -- recursive least squares, Eqs. (4.20)-(4.21) in standard form (ERRATA);
- :mod:`.pi_fit` -- PI weight fit with fixed thresholds: NNLS and Levenberg-Marquardt;
- :mod:`.fit_metrics` -- RMSE, fit %, error as % of the output range.

Parameter convention shared by ARX and RLS: ``theta = [-a_1..-a_na, b_1..b_nb]`` on
``phi(k) = [y(k-1)..y(k-na), u(k-nk)..u(k-nk-nb+1)]`` (see :mod:`.arx`).
"""

import importlib

#: Public name -> the submodule defining it, imported on first use (PEP 562): a user of one
#: submodule (the acquire stage's ``workbench.ident.lag``) does not pay for the others'
#: imports (``arx_output_error`` needs scipy.signal, about 0.5 s).
_WHERE = {
    "ARXModel": "arx",
    "ARXFit": "arx_fit",
    "ARXValidation": "arx_fit",
    "arx_regressors": "arx_fit",
    "fit_arx_ls": "arx_fit",
    "validate_arx": "arx_fit",
    "refine_output_error": "arx_output_error",
    "error_percent_of_range": "fit_metrics",
    "fit_percent": "fit_metrics",
    "output_range": "fit_metrics",
    "rmse": "fit_metrics",
    "PIFit": "pi_fit",
    "fit_pi": "pi_fit",
    "pi_regressors": "pi_fit",
    "RLS": "rls",
    "RLSRun": "rls",
    "rls_run": "rls",
}

__all__ = sorted(_WHERE)


def __getattr__(name: str):
    if name not in _WHERE:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f"{__name__}.{_WHERE[name]}"), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_WHERE))
