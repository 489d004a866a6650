"""Hysteresis operators and models (thesis §1.3.2, §2.3, §5.2).

- :mod:`.play` -- play operator, Eqs. (1.7)-(1.8);
- :mod:`.stop` -- stop operator, Eqs. (1.3)-(1.4);
- :mod:`.pi_model` -- classical PI model with play operators, Eq. (1.10);
- :mod:`.inverse` -- analytic inverse PI model, Eqs. (2.1)-(2.4) (ERRATA 1);
- :mod:`.bouc_wen` -- continuous Bouc-Wen (5.1)-(5.2), pseudo discrete-time Bouc-Wen (5.10).
"""

from workbench.hysteresis.bouc_wen import (
    ContinuousBoucWenParams,
    PseudoBoucWenParams,
    PseudoBoucWenStepper,
    figure_5_1_input,
    pseudo_bouc_wen,
    pseudo_bouc_wen_update,
    pseudo_derivative,
    simulate_bouc_wen,
)
from workbench.hysteresis.inverse import (
    compare_to_printed,
    errata_printed_recipe,
    inverse_initial_state,
    inverse_pi,
    inverse_table,
    thesis_table_2_2_as_printed,
)
from workbench.hysteresis.pi_model import PIModel, PIStepper, pi_output, pi_step_kernel
from workbench.hysteresis.play import play_operator, play_operators, play_update
from workbench.hysteresis.stop import stop_operator, stop_update

__all__ = [
    "ContinuousBoucWenParams",
    "PIModel",
    "PIStepper",
    "PseudoBoucWenParams",
    "PseudoBoucWenStepper",
    "compare_to_printed",
    "errata_printed_recipe",
    "figure_5_1_input",
    "inverse_initial_state",
    "inverse_pi",
    "inverse_table",
    "pi_output",
    "pi_step_kernel",
    "play_operator",
    "play_operators",
    "play_update",
    "pseudo_bouc_wen",
    "pseudo_bouc_wen_update",
    "pseudo_derivative",
    "simulate_bouc_wen",
    "stop_operator",
    "stop_update",
    "thesis_table_2_2_as_printed",
]
