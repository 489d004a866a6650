"""System identification (thesis §2.2, §3.2, §4.3.1, Appendix A).

- :mod:`.arx` -- ARX model (Eqs. 3.1-3.2); :mod:`.arx_fit` -- least squares (Eqs. 3.2-3.5)
  and validation; :mod:`.arx_output_error` -- the output-error refinement (ERRATA 3);
- :mod:`.rls` -- recursive least squares, Eqs. (4.20)-(4.21) in standard form (ERRATA);
- :mod:`.pi_fit` -- PI weight fit with fixed thresholds: NNLS and Levenberg-Marquardt;
- :mod:`.fit_metrics` -- RMSE, fit %, error as % of the output range.

Parameter convention shared by ARX and RLS: ``theta = [-a_1..-a_na, b_1..b_nb]`` on
``phi(k) = [y(k-1)..y(k-na), u(k-nk)..u(k-nk-nb+1)]`` (see :mod:`.arx`).
"""

from workbench.ident.arx import ARXModel
from workbench.ident.arx_fit import ARXFit, ARXValidation, arx_regressors, fit_arx_ls, validate_arx
from workbench.ident.arx_output_error import refine_output_error
from workbench.ident.fit_metrics import error_percent_of_range, fit_percent, output_range, rmse
from workbench.ident.pi_fit import PIFit, fit_pi, pi_regressors
from workbench.ident.rls import RLS, RLSRun, rls_run

__all__ = [
    "ARXFit",
    "ARXModel",
    "ARXValidation",
    "PIFit",
    "RLS",
    "RLSRun",
    "arx_regressors",
    "error_percent_of_range",
    "fit_arx_ls",
    "fit_percent",
    "fit_pi",
    "output_range",
    "pi_regressors",
    "refine_output_error",
    "rls_run",
    "rmse",
    "validate_arx",
]
