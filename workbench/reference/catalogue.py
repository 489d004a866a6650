"""The catalogue: the thesis's vocabulary, defined once (ARCHITECTURE "one home for each fact").

Everything that names a reference, a controller variant or a printed thesis number looks it up
here: the stages, the metrics, the report and the recording. Thesis numbers are read from the
shipped CSVs of :mod:`workbench.reference` and nowhere else.

- :data:`REFERENCES`: the four references of §2.4 (name, label, frequencies, Table 6.1 column,
  zoom window, period).
- :data:`VARIANTS`: the controller variants (key, label, Table 6.1 row, thesis or beyond, the
  artifacts each needs, and how to build it as ``"module:function"``, imported only when a
  case is built, so the catalogue imports no controller).
- :func:`thesis_number`, :func:`table_6_1_thesis`, :func:`thesis_text_percent`,
  :func:`thesis_compute_ms`: the printed numbers.
- :func:`main_campaign`: the one filter for "the main campaign" (unlabelled cases).

A variant outside the workbench is named ``package.module:Factory`` in a pipeline file or
``--set trials.controllers=...``; :func:`variant` resolves it, :func:`external_variant`
describes it (see :mod:`workbench.campaign.variants` for the factory contract). One function
gives every variant's label: ``variant(key).label``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cache
from typing import Literal

import pandas as pd

from workbench.reference import load_table

__all__ = [
    "REFERENCES",
    "VARIANTS",
    "Reference",
    "Variant",
    "main_campaign",
    "reference_info",
    "table_5_1_forgetting",
    "table_5_1_thesis",
    "table_6_1_thesis",
    "thesis_compute_ms",
    "thesis_number",
    "thesis_text_percent",
    "thesis_variants",
    "beyond_variants",
    "external_variant",
    "variant",
]


@dataclass(frozen=True)
class Reference:
    """One reference trajectory of §2.4.

    Parameters
    ----------
    name : str
        Key used in artifacts and case ids (``"yd1"``).
    label : str
        Human label for titles and tables (``"1 Hz"``).
    frequencies_hz : tuple of float
        The sinusoids' frequencies, Hz.
    table_6_1_column : str
        Column of ``table_6_1_max_error_percent.csv``.
    zoom_window_s : float
        Length of the zoomed window at the end of a trial in the tracking figures, s.
    period_s : float
        Period of the whole reference, s (the least common period of its sinusoids): what
        repetitive and learning controllers need. y_d4 = 5 Hz + 0.5 Hz has period 2 s.
    """

    name: str
    label: str
    frequencies_hz: tuple[float, ...]
    table_6_1_column: str
    zoom_window_s: float
    period_s: float

    @property
    def short_label(self) -> str:
        """``"y_d1 1 Hz"``: the thesis's symbol and the label."""
        return f"y_d{self.name[2:]} {self.label}"


#: The four references of §2.4 (signals.reference builds them; amplitude 10 µm).
REFERENCES: dict[str, Reference] = {
    r.name: r
    for r in (
        Reference("yd1", "1 Hz", (1.0,), "yd1_1Hz", 2.0, 1.0),
        Reference("yd2", "10 Hz", (10.0,), "yd2_10Hz", 0.3, 0.1),
        Reference("yd3", "30 Hz", (30.0,), "yd3_30Hz", 0.1, 1.0 / 30.0),
        Reference("yd4", "5 Hz + 0.5 Hz", (5.0, 0.5), "yd4_multi", 1.0, 2.0),
    )
}


def reference_info(name: str) -> Reference:
    """The :class:`Reference` called ``name``; ``ValueError`` naming ``reference`` otherwise."""
    try:
        return REFERENCES[name]
    except (KeyError, TypeError):
        raise ValueError(
            f"reference: must be one of {', '.join(REFERENCES)}, got {name!r}"
        ) from None


@dataclass(frozen=True)
class Variant:
    """One controller variant of the campaign.

    Parameters
    ----------
    key : str
        Name in pipeline files, case ids and artifacts (``"ampc_np3"``).
    label : str
        Human label for titles, legends and tables.
    origin : {"thesis", "beyond", "external"}
        A controller the thesis compares, one of the workbench's beyond it (§6.3 and later
        work), or one defined outside the workbench (``package.module:Factory``).
    table_6_1_row : str or None
        Row of ``table_6_1_max_error_percent.csv`` it is compared with (None beyond the thesis).
    needs : tuple of str
        Artifacts of earlier stages the variant's build takes (e.g. ``"pi_model"``).
    build : str
        ``"module:function"``: ``function(context) -> Controller`` (see
        :mod:`workbench.campaign.variants`), imported only when a case is built.
    options : dict
        Fixed options of the variant (e.g. ``{"n_p": 5}``).
    """

    key: str
    label: str
    origin: Literal["thesis", "beyond", "external"]
    table_6_1_row: str | None
    needs: tuple[str, ...]
    build: str
    options: dict = field(default_factory=dict)

    @property
    def is_thesis(self) -> bool:
        return self.origin == "thesis"

    def to_dict(self) -> dict:
        """Plain JSON-ready dict (for artifact metadata); inverse of :meth:`from_dict`."""
        return {
            "key": self.key,
            "label": self.label,
            "origin": self.origin,
            "table_6_1_row": self.table_6_1_row,
            "needs": list(self.needs),
            "build": self.build,
            "options": dict(self.options),
        }

    @classmethod
    def from_dict(cls, d: dict) -> Variant:
        """The variant :meth:`to_dict` describes."""
        return cls(
            d["key"],
            d["label"],
            d["origin"],
            d.get("table_6_1_row"),
            tuple(d.get("needs", ())),
            d["build"],
            dict(d.get("options", {})),
        )


_B = "workbench.campaign.variants"

#: The workbench's own variants: the six the thesis compares (AMPC at N_p = 3 and 5 share
#: Table 6.1's AMPC row; §4.4 says their errors are "almost the same"), then beyond it.
VARIANTS: dict[str, Variant] = {
    v.key: v
    for v in (
        Variant(
            "feedforward",
            "feedforward (inverse PI)",
            "thesis",
            "feedforward_inverse_pi",
            ("pi_model",),
            f"{_B}:build_feedforward",
        ),
        Variant("pi", "PI control", "thesis", "pi_control", (), f"{_B}:build_pi"),
        Variant("mpc", "MPC (N_p = 3)", "thesis", "mpc", ("arx_models",), f"{_B}:build_mpc"),
        Variant("ampc_np3", "AMPC (N_p = 3)", "thesis", "ampc", (), f"{_B}:build_ampc", {"n_p": 3}),
        Variant("ampc_np5", "AMPC (N_p = 5)", "thesis", "ampc", (), f"{_B}:build_ampc", {"n_p": 5}),
        Variant("mrac", "MRAC", "thesis", "mrac", (), f"{_B}:build_mrac"),
        Variant(
            "ff_pi",
            "feedforward + PI",
            "beyond",
            None,
            ("pi_model", "lag_model"),
            f"{_B}:build_ff_pi",
        ),
        Variant(
            "ff_asym",
            "asymmetric-PI feedforward",
            "beyond",
            None,
            ("asym_pi_model",),
            f"{_B}:build_ff_asym",
        ),
        Variant(
            "ff_asym_pi",
            "asymmetric-PI feedforward + PI",
            "beyond",
            None,
            ("asym_pi_model", "lag_model"),
            f"{_B}:build_ff_asym_pi",
        ),
        Variant(
            "zpetc_ff_pi",
            "ZPETC + inverse-PI feedforward + PI",
            "beyond",
            None,
            ("pi_model", "lag_model"),
            f"{_B}:build_zpetc_ff_pi",
        ),
        Variant(
            "zpetc_inv_pi",
            "ZPETC feedforward + PI through the inverse",
            "beyond",
            None,
            ("pi_model", "lag_model"),
            f"{_B}:build_zpetc_inv_pi",
        ),
        Variant(
            "zpetc_ff_ampc",
            "ZPETC + inverse-PI feedforward + AMPC",
            "beyond",
            None,
            ("pi_model", "lag_model"),
            f"{_B}:build_zpetc_ff_ampc",
        ),
        Variant(
            "repetitive",
            "repetitive control (ZPETC base)",
            "beyond",
            None,
            ("pi_model", "lag_model"),
            f"{_B}:build_repetitive",
        ),
        Variant(
            "ilc",
            "inverse-model ILC (replay)",
            "beyond",
            None,
            ("learned_feedforward",),
            f"{_B}:build_ilc",
        ),
    )
}


def _import_factory(spec: str):
    import importlib

    module_name, _, attr = spec.partition(":")
    if not module_name or not attr:
        raise ValueError(f"controller: expected 'package.module:Factory', got {spec!r}")
    try:
        module = importlib.import_module(module_name)
    except ImportError as exc:
        raise ValueError(f"controller: cannot import {module_name!r} for {spec!r}: {exc}") from None
    try:
        return getattr(module, attr)
    except AttributeError:
        raise ValueError(f"controller: {module_name!r} has no {attr!r}") from None


def external_variant(
    build: str,
    *,
    key: str | None = None,
    label: str | None = None,
    needs: tuple[str, ...] | list[str] | None = None,
    options: dict | None = None,
) -> Variant:
    """Describe a variant defined outside the workbench by its factory ``"package.module:F"``.

    The factory is imported (its module must be importable: see the trials stage's
    ``python_path``). Missing arguments come from the factory's attributes ``key`` (default
    the attribute name in lower case), ``label`` (default the key), ``needs`` (default none)
    and ``options`` (default none).
    """
    factory = _import_factory(build)
    if not callable(factory):
        raise ValueError(f"controller: {build!r} is not callable")
    key = key or getattr(factory, "key", None) or build.partition(":")[2].lower()
    if key in VARIANTS:
        raise ValueError(f"controller: external variant key {key!r} is a workbench variant")
    label = label or getattr(factory, "label", None) or key
    needs = tuple(needs if needs is not None else getattr(factory, "needs", ()))
    opts = dict(options if options is not None else getattr(factory, "options", {}))
    return Variant(str(key), str(label), "external", None, needs, build, opts)


def variant(name: str, external: dict | None = None) -> Variant:
    """The variant called ``name``: a workbench key, a key of ``external`` (key ->
    :class:`Variant` or its :meth:`Variant.to_dict`, e.g. from an artifact's metadata), or an
    external factory ``"package.module:Factory"`` (:func:`external_variant`).

    ``ValueError`` naming ``controller`` otherwise.
    """
    if isinstance(name, str) and name in VARIANTS:
        return VARIANTS[name]
    found = (external or {}).get(name)
    if isinstance(found, Variant):
        return found
    if isinstance(found, dict):
        return Variant.from_dict(found)
    if isinstance(name, str) and ":" in name:
        return external_variant(name)
    raise ValueError(
        f"controller: must be one of {sorted(VARIANTS)} or 'package.module:Factory', got {name!r}"
    )


def thesis_variants() -> tuple[str, ...]:
    """Keys of the variants the thesis compares, in Table 6.1's order."""
    return tuple(k for k, v in VARIANTS.items() if v.is_thesis)


def beyond_variants() -> tuple[str, ...]:
    """Keys of the workbench's own variants beyond the thesis."""
    return tuple(k for k, v in VARIANTS.items() if not v.is_thesis)


def main_campaign(df: pd.DataFrame) -> pd.DataFrame:
    """Rows of the main campaign: the unlabelled cases (``label == ""``).

    Labelled cases (the deliberately unstable PI, MPC "hold", sensitivity settings) are extra
    runs beside the campaign; they never fill a Table 6.1 cell.
    """
    if "label" not in df.columns:
        return df
    return df[df["label"].fillna("") == ""]


# ------------------------------------------------------------------ printed numbers
@cache
def _other_figures() -> pd.DataFrame:
    return load_table("other_reported_figures").set_index("quantity")


def thesis_number(quantity: str) -> float:
    """A number the thesis's text reports (``other_reported_figures.csv``), as a float.

    ``ValueError`` naming ``quantity`` when it is unknown or not a plain number (e.g.
    ``"15 +/- 3"``).
    """
    fig = _other_figures()
    if quantity not in fig.index:
        raise ValueError(f"quantity: not in other_reported_figures.csv: {quantity!r}")
    raw = fig.loc[quantity, "value"]
    try:
        return float(raw)
    except ValueError:
        raise ValueError(f"quantity: {quantity!r} is not a plain number ({raw!r})") from None


def thesis_where(quantity: str) -> str:
    """Where the thesis states ``quantity`` (``other_reported_figures.csv``)."""
    fig = _other_figures()
    if quantity not in fig.index:
        raise ValueError(f"quantity: not in other_reported_figures.csv: {quantity!r}")
    return str(fig.loc[quantity, "where"])


@cache
def table_5_1_forgetting() -> tuple[float, float]:
    """λ and ϑ of Table 5.1 (Eqs. 5.7, 5.10), the same for every reference; ``ValueError``
    if the transcribed rows disagree."""
    t = load_table("table_5_1_mrac_settings")
    lam, vartheta = set(t["lambda"]), set(t["vartheta"])
    if len(lam) != 1 or len(vartheta) != 1:
        raise ValueError("table_5_1_mrac_settings: lambda/vartheta differ between references")
    return float(lam.pop()), float(vartheta.pop())


@cache
def table_5_1_thesis() -> pd.DataFrame:
    """Table 5.1 as printed, indexed by reference name; the sampling time as printed is
    ``sampling_time_s`` (0.005 s for y_d3, y_d4: ERRATA 8 reads it as 0.0005 s)."""
    t = load_table("table_5_1_mrac_settings").set_index("reference")
    return t.rename(columns={"sampling_time_s_as_printed": "sampling_time_s"})


@cache
def table_6_1_thesis() -> pd.DataFrame:
    """Table 6.1 as printed, percent, indexed by Table 6.1 row, columns by reference name."""
    t = load_table("table_6_1_max_error_percent").set_index("controller")
    return t.rename(columns={r.table_6_1_column: r.name for r in REFERENCES.values()})


def thesis_cell(variant_key: str, reference: str) -> float:
    """Table 6.1's printed value for a variant on a reference (NaN beyond the thesis)."""
    row = VARIANTS[variant_key].table_6_1_row if variant_key in VARIANTS else None
    t = table_6_1_thesis()
    if row is None or row not in t.index:
        return math.nan
    return float(t.loc[row, reference])


#: other_reported_figures.csv rows that give a max error beside Table 6.1 (ERRATA 9):
#: quantity -> (variant, reference). The text's AMPC numbers are §4.3.2.1's (N_p = 3).
_TEXT_ERRORS: dict[str, tuple[str, str]] = {
    "ampc_1hz_max_steady_state_error": ("ampc_np3", "yd1"),
    "ampc_10hz_max_steady_state_error": ("ampc_np3", "yd2"),
    "ampc_30hz_max_steady_state_error": ("ampc_np3", "yd3"),
    "ampc_multi_max_steady_state_error": ("ampc_np3", "yd4"),
    "mpc_30hz_max_tracking_error": ("mpc", "yd3"),
    "mrac_1hz_max_steady_state_error": ("mrac", "yd1"),
    "mrac_10hz_max_steady_state_error": ("mrac", "yd2"),
    "mrac_30hz_max_steady_state_error": ("mrac", "yd3"),
    "mrac_multi_max_steady_state_error": ("mrac", "yd4"),
}

#: The amplitude of every reference, µm (§2.4), read from nowhere but signals' definition;
#: the text's µm values (§5.5) are converted with it.
_AMPLITUDE_UM = 10.0


@cache
def thesis_text_percent() -> dict[tuple[str, str], tuple[float, str]]:
    """Numbers the thesis's text gives beside Table 6.1, percent (ERRATA 9).

    ``(variant, reference) -> (value, where)``; §5.5's MRAC values in µm are converted to
    percent of the 10 µm amplitude.
    """
    fig = _other_figures()
    out: dict[tuple[str, str], tuple[float, str]] = {}
    for quantity, key in _TEXT_ERRORS.items():
        value = float(fig.loc[quantity, "value"])
        if fig.loc[quantity, "unit"] == "um":
            value = 100.0 * value / _AMPLITUDE_UM
        where = str(fig.loc[quantity, "where"]).split(" (")[0].replace("section ", "§")
        out[key] = (value, where)
    return out


#: other_reported_figures.csv rows of §4.4's mean computation times: quantity -> the cases
#: they describe (AMPC N_p = 5 is one number for every reference).
_COMPUTE_TIMES: dict[str, tuple[tuple[str, str], ...]] = {
    "ampc_np3_mean_compute_time_1hz": (("ampc_np3", "yd1"),),
    "ampc_np3_mean_compute_time_10hz": (("ampc_np3", "yd2"),),
    "ampc_np3_mean_compute_time_30hz": (("ampc_np3", "yd3"),),
    "ampc_np5_mean_compute_time": (("ampc_np5", "yd1"), ("ampc_np5", "yd2"), ("ampc_np5", "yd3")),
}


@cache
def thesis_compute_ms() -> dict[tuple[str, str], float]:
    """§4.4 mean computation time per step, ms: ``(variant, reference) -> ms``."""
    fig = _other_figures()
    return {
        case: float(fig.loc[q, "value"]) for q, cases in _COMPUTE_TIMES.items() for case in cases
    }
