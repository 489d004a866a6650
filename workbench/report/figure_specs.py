"""The thesis's data figures: the registry of what each one shows.

:data:`FIGURES` maps every thesis figure number that shows data (Figs. 2.1-2.4, 2.6-2.13,
3.1-3.2, 3.4-3.11, 4.2-4.37, 5.1-5.20; the block diagrams 1.x, 2.5, 3.3 and 4.1 are not data)
to a :class:`FigureSpec`: the plot kind (a key of :data:`workbench.report.plots.PLOTS`), the
data set, the controller variant and reference, and the thesis's caption. :data:`FAMILIES`
orders them by thesis section, with the section titles of the index in
:data:`FAMILY_TITLES`.
"""

from __future__ import annotations

from dataclasses import dataclass

import pandas as pd

from workbench.controllers.ampc import ESTIMATE_NOTE as AMPC_ESTIMATE_NOTE
from workbench.reference.catalogue import REFERENCES, VARIANTS


@dataclass(frozen=True)
class FigureSpec:
    """One thesis figure.

    Attributes
    ----------
    number : str
        Thesis figure number, e.g. ``"4.18"``.
    kind : str
        Plot kind, a key of :data:`workbench.report.plots.PLOTS`.
    source : str
        ``"trial"`` (a closed-loop trace), ``"ident:<name>"`` (``identification[name]``) or
        ``"sim:<name>"`` (``simulations[name]``) or ``"learning:<name>"`` (``learning[name]``,
        beyond the thesis).
    family : str
        Thesis section the figure belongs to (``"pi_identification"``, ``"feedforward"``, ...).
    caption : str
        The thesis's caption (list of figures), with ERRATA typos corrected and noted.
    controller, reference : str or None
        For trial figures: registry controller key and reference name (``"yd1"``..``"yd4"``).
    note : str
        Where the caption differs from the print, or how the figure is read.
    """

    number: str
    kind: str
    source: str
    family: str
    caption: str
    controller: str | None = None
    reference: str | None = None
    note: str = ""

    @property
    def filename_stem(self) -> str:
        """``fig_<chapter>_<nn>``, e.g. ``fig_4_07`` (sorts in thesis order)."""
        chap, num = self.number.split(".")
        return f"fig_{chap}_{int(num):02d}"

    @property
    def title(self) -> str:
        return f"Fig. {self.number} — {self.caption}"


def _fig_sort_key(number: str) -> tuple[int, int]:
    a, b = number.split(".")
    return int(a), int(b)


def _build_registry() -> tuple[FigureSpec, ...]:
    refs = tuple(REFERENCES)
    # The thesis's captions name the single-frequency references by frequency and y_d4 as
    # "multiple frequencies signal".
    hz = {r: REFERENCES[r].label for r in refs if len(REFERENCES[r].frequencies_hz) == 1}
    specs: list[FigureSpec] = []

    def add(number, kind, source, family, caption, controller=None, reference=None, note=""):
        specs.append(FigureSpec(number, kind, source, family, caption, controller, reference, note))

    pid, arx = "pi_identification", "arx_identification"
    add("2.1", "ident_output", "ident:pi", pid, "Comparison of measured output and model output")
    add(
        "2.2",
        "ident_error",
        "ident:pi",
        pid,
        "Difference between measured output and calculated PI model output",
    )
    add("2.3", "ident_error_vs_input", "ident:pi", pid, "Input and output error")
    add("2.4", "ident_loop", "ident:pi", pid, "Comparison of hysteresis loop")
    add("3.1", "ident_io", "ident:arx", arx, "Input and output signal for identification")
    add(
        "3.2",
        "ident_output",
        "ident:arx",
        arx,
        "Comparison of measured output and identified output",
    )
    add(
        "5.1",
        "model_loop",
        "sim:bouc_wen_loop",
        "bouc_wen",
        "Hysteresis curve by model (5.10)",
        note="The thesis's caption says 'model (3.16)'; it means (5.10) (ERRATA, typos).",
    )
    add(
        "5.2",
        "measured_loop",
        "ident:pi",
        "bouc_wen",
        "Hysteresis curve by PEA",
        note="The rig's measured loop from the PI identification run (§2.2).",
    )
    add(
        "5.3",
        "sim_error_input",
        "sim:mrac_simulation",
        "bouc_wen",
        "Tracking error and input for simulation",
    )
    for i, r in enumerate(refs):
        # Chapter 2, §2.5: feedforward compensation, (input, error) per reference.
        lab = f"({hz[r]})" if r in hz else "with multiple frequencies signal"
        ff = "feedforward compensation"
        add(f"2.{6 + 2 * i}", "input", "trial", "feedforward",
            f"Control input of {ff} {lab}", "feedforward", r)  # fmt: skip
        add(f"2.{7 + 2 * i}", "error", "trial", "feedforward",
            f"Tracking error of {ff} {lab}", "feedforward", r)  # fmt: skip
        # Chapter 3, §3.4: PI control, (input, tracking) per reference.
        what = f"y_d{r[2]}(k) ({hz[r]})" if r in hz else "multiple frequencies signal"
        add(f"3.{4 + 2 * i}", "input", "trial", "pi_control",
            f"Control input for {what} in PI control", "pi", r)  # fmt: skip
        add(f"3.{5 + 2 * i}", "tracking", "trial", "pi_control",
            f"Tracking result for {what} in PI control", "pi", r)  # fmt: skip
        # Chapter 4, §4.2.2: MPC, (input, tracking) per reference.
        mp = f"MPC ({hz[r]})" if r in hz else "MPC with multiple frequencies signal"
        add(f"4.{2 + 2 * i}", "input", "trial", "mpc",
            f"Control input for {mp} (3 predictive steps)", "mpc", r)  # fmt: skip
        add(f"4.{3 + 2 * i}", "tracking", "trial", "mpc",
            f"Tracking result for {mp} (3 predictive steps)", "mpc", r)  # fmt: skip
        # §4.3.2: AMPC N_p = 3, five figures per reference; N_p = 5, two per reference.
        am = f"AMPC ({hz[r]})" if r in hz else "AMPC with multiple frequencies signal"
        base = 10 + 5 * i
        five = [
            ("input", "Control input for"),
            ("estimates", "Estimated parameters for"),
            ("tracking", "Tracking results for"),
            ("error", "Tracking error for"),
            ("compute", "Computation time for"),
        ]
        for j, (kind, what_) in enumerate(five):
            note = ""
            if kind == "estimates":
                note = AMPC_ESTIMATE_NOTE
            if base + j == 13:
                note = (
                    "The list of figures captions Fig. 4.13 'Tracking results'; §4.3.2.1 says "
                    "it shows the tracking error, which is what is plotted."
                )
            add(f"4.{base + j}", kind, "trial", "ampc",
                f"{what_} {am} (3 predictive steps)", "ampc_np3", r, note)  # fmt: skip
        add(f"4.{30 + 2 * i}", "error", "trial", "ampc",
            f"Tracking error for {am} (5 predictive steps)", "ampc_np5", r)  # fmt: skip
        add(f"4.{31 + 2 * i}", "compute", "trial", "ampc",
            f"Computation time for {am} (5 predictive steps)", "ampc_np5", r)  # fmt: skip
    # Chapter 5, §5.5: MRAC, 5.4-5.7 at 1 Hz plus 5.8 compute time; then 4 per reference.
    mrac_start = {"yd1": 4, "yd2": 9, "yd3": 13, "yd4": 17}
    for r in refs:
        at = f"at {hz[r]}" if r in hz else "for multiple frequencies signal"
        ctrl_in = (
            f"Control input for experiment {at} in MRAC"
            if r in hz
            else "Control input for multiple frequencies signal in MRAC"
        )
        four = [
            ("input", ctrl_in),
            ("estimates", f"Estimated parameters {at} in MRAC"),
            ("tracking", f"Measured output and reference output {at} in MRAC"),
            ("error", f"Tracking error {at} in MRAC"),
        ]
        for j, (kind, cap) in enumerate(four):
            add(f"5.{mrac_start[r] + j}", kind, "trial", "mrac", cap, "mrac", r)
    add("5.8", "compute", "trial", "mrac", "Computation time in MRAC", "mrac", "yd1",
        "Plotted for the 1 Hz experiment, as in §5.5.")  # fmt: skip
    specs.sort(key=lambda s: _fig_sort_key(s.number))
    numbers = [s.number for s in specs]
    assert len(set(numbers)) == len(numbers), "duplicate figure numbers in the registry"
    return tuple(specs)


#: Families (thesis sections) in order.
FAMILIES: tuple[str, ...] = (
    "pi_identification",
    "feedforward",
    "arx_identification",
    "pi_control",
    "mpc",
    "ampc",
    "bouc_wen",
    "mrac",
    "learning",
)
#: Section titles of the families in the index.
FAMILY_TITLES: dict[str, str] = {
    "pi_identification": "Chapter 2 — PI model identification (§2.2)",
    "feedforward": "Chapter 2 — Feedforward compensation with the inverse PI model (§2.5)",
    "arx_identification": "Chapter 3 — ARX identification (§3.2)",
    "pi_control": "Chapter 3 — PI control (§3.4)",
    "mpc": "Chapter 4 — MPC (§4.2.2)",
    "ampc": "Chapter 4 — Adaptive MPC (§4.3.2)",
    "bouc_wen": "Chapter 5 — Pseudo Bouc-Wen model and MRAC simulation (§5.2, §5.4)",
    "mrac": "Chapter 5 — MRAC experiments (§5.5)",
    "learning": "Beyond the thesis — learning control (issue 13)",
}
#: The registry: every data figure of the thesis, in thesis order.
FIGURES: tuple[FigureSpec, ...] = _build_registry()
#: Figures beyond the thesis (numbered B.n), drawn after the thesis's.
BEYOND_FIGURES: tuple[FigureSpec, ...] = (
    FigureSpec(
        "B.1",
        "learning_convergence",
        "learning:convergence",
        "learning",
        "Inverse-model ILC: max steady-state error against iteration, per reference",
        note="The learning stage's learning_convergence; the dashed line is the sensor floor.",
    ),
) + tuple(  # B.2-B.21: tracking with zoom of the issue-13 variants, four references each
    FigureSpec(f"B.{2 + 4 * i + j}", "tracking", "trial", "learning",
               f"Tracking result of {VARIANTS[v].label}, {REFERENCES[r].label}", v, r)
    for i, v in enumerate(("zpetc_ff_pi", "zpetc_ff_ampc", "repetitive", "ilc", "zpetc_inv_pi"))
    for j, r in enumerate(REFERENCES)
)  # fmt: skip
#: B.22: Lemma 1's projections in the §5.4 simulation (issue 10).
BEYOND_FIGURES += (
    FigureSpec(
        "B.22",
        "lyapunov",
        "sim:mrac_simulation",
        "bouc_wen",
        "Lyapunov function (5.25) of the §5.4 simulation, both projections",
        note="Beyond the thesis: L(k) = α̃² + β̃² + γ̃²; steps where L grew are marked "
        "(workbench.controllers.mrac, projection).",
    ),
)
#: Every figure the report draws: the thesis's, then those beyond it.
REPORT_FIGURES: tuple[FigureSpec, ...] = FIGURES + BEYOND_FIGURES
if (
    not {s.family for s in REPORT_FIGURES} <= set(FAMILIES) == set(FAMILY_TITLES)
):  # pragma: no cover
    raise RuntimeError("figure registry: a family is missing from FAMILIES or FAMILY_TITLES")


def figure_spec(number: str) -> FigureSpec:
    """The registry entry of figure ``number`` (thesis ``"4.18"``, or beyond it ``"B.1"``)."""
    for s in REPORT_FIGURES:
        if s.number == number:
            return s
    raise ValueError(f"number: no data figure {number!r} in the registry")


def registry_frame() -> pd.DataFrame:
    """The registry as a DataFrame (number, kind, source, family, controller, reference,
    caption, note, file stem)."""
    return pd.DataFrame(
        [
            {
                "number": s.number,
                "kind": s.kind,
                "source": s.source,
                "family": s.family,
                "controller": s.controller,
                "reference": s.reference,
                "caption": s.caption,
                "note": s.note,
                "file_stem": s.filename_stem,
            }
            for s in REPORT_FIGURES
        ]
    )


__all__ = [
    "BEYOND_FIGURES",
    "FAMILIES",
    "FAMILY_TITLES",
    "FIGURES",
    "REPORT_FIGURES",
    "FigureSpec",
    "figure_spec",
    "registry_frame",
]
