"""How each controller variant is built: one typed build context, one function per variant.

The catalogue (:data:`workbench.reference.catalogue.VARIANTS`) names each variant's builder
as ``"module:function"``; :func:`build_controller` imports it and calls it with a
:class:`BuildContext`. No switch on variant names exists anywhere else.

Thesis settings of the workbench's variants (each controller module documents its readings):

=========== ========================================================================
variant     settings
=========== ========================================================================
feedforward inverse PI by Eqs. (2.2)–(2.4) of the model chosen by ``feedforward_inverse``
            (identified, Table 2.1, or Table 2.2 as printed: ERRATA 1), §2.3
pi          K_p, K_i of §3.4 applied as K_i·T_s (ERRATA 4)
mpc         the ARX model chosen by ``mpc_model`` (Table 3.1 with a₂ < 0: ERRATA 2), §4.2.2
ampc_np3/5  RLS + MPC with N_p = 3 or 5, §4.3.2
mrac        Table 5.1 per reference (Δt = 0.0005 s, ERRATA 8), Γ × ``mrac_gain_scale``, §5.5
ff_pi       beyond the thesis (§6.3): the feedforward above + PI, its gains by
            ``feedback_gains`` (default "gain_margin": the §3.4 gains, scaled down where the
            loop's gain margin at the inverted model's largest incremental gain, with the
            identified ``lag_model``, is below 2; :mod:`workbench.controllers.ff_feedback`.
            "thesis": as §3.4)
ff_asym     beyond: feedforward by the asymmetric PI model's numerical inverse
ff_asym_pi  beyond: ff_asym + PI (gains as ff_pi)
zpetc_ff_pi beyond (issue 13): ZPETC of the identified lag (``lag_model``) + inverse PI
            (identified ``pi_model``) feedforward with preview, + PI feedback (gains as ff_pi)
zpetc_inv_pi   beyond: the same ZPETC, with the PI (µm/µm) correcting the displacement the
            inverse PI model is asked for; its gains by ``feedback_gains = "max_integral"``
            (the largest K_i at a maximum sensitivity of 1.7 with the identified lag, MIGO;
            "gain_margin": K_i/K_p of §3.4 at a gain margin of 2)
zpetc_ff_ampc  beyond: the same feedforward + AMPC (N_p = 3) on its deviation
repetitive  beyond: repetitive control on the ZPETC feedforward with the PI through the
            inverse (``base``: "inverse_loop_pi", or "open_loop"), the reference's period
            from the catalogue
ilc         beyond: replay of the learning stage's ``learned_feedforward`` (inverse-model ILC)
=========== ========================================================================

An external variant
-------------------
A controller outside the workbench is a factory ``package.module:Factory``: a callable taking
one :class:`BuildContext` and returning a :class:`~workbench.controllers.base.Controller`
(a class whose ``__init__`` takes the context does). Its key, label, needed artifacts and
fixed options are the factory's attributes ``key``, ``label``, ``needs``, ``options``, or the
fields of a ``[[stages.trials.params.external]]`` table (``build``, ``key``, ``label``,
``needs``, ``options``); see :func:`workbench.reference.catalogue.external_variant` and
``examples/lead_lag/``.
"""

from __future__ import annotations

import importlib
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from workbench.controllers.ampc import AMPC, AMPCParams
from workbench.controllers.base import CommandLimits, Controller
from workbench.controllers.feedforward import FeedforwardInversePI, FeedforwardParams
from workbench.controllers.ff_feedback import (
    FeedforwardFeedback,
    FeedforwardFeedbackParams,
    feedback_pi_params,
    inverse_loop_pi_params,
)
from workbench.controllers.mpc import MPC, MPCParams
from workbench.controllers.mrac import MRACController, table_5_1_settings
from workbench.controllers.pi import PIController, PIParams
from workbench.controllers.repetitive import RepetitiveController, RepetitiveParams
from workbench.controllers.zpetc import (
    ZPETCFeedbackParams,
    ZPETCFeedforwardAMPC,
    ZPETCFeedforwardPI,
    ZPETCInverseLoopPI,
    ZPETCParams,
)
from workbench.ident.arx import ARXModel
from workbench.learning import LearnedFeedforward, LearnedFeedforwardParams
from workbench.reference.catalogue import Variant, reference_info
from workbench.validation import check_positive

__all__ = [
    "FEEDFORWARD_SOURCES",
    "kernel_variants",
    "stand_in_models",
    "MPC_MODELS",
    "BuildContext",
    "Knobs",
    "build_controller",
    "merge_options",
]

#: ``feedforward_inverse`` values: the identified model, Table 2.1, or Table 2.2 as printed.
FEEDFORWARD_SOURCES = ("identified", "table_2_1", "printed")
#: ``mpc_model`` value -> row of the ``arx_models`` artifact.
MPC_MODELS = {
    "table_3_1": "thesis_table_3_1_a2_minus",
    "least_squares": "least_squares",
    "output_error": "output_error",
}
#: FeedforwardParams fields of a feedforward + feedback variant (the rest go to the PI).
_FF_KEYS = ("model", "table", "printed_sign", "target", "u_range_V")


@dataclass(frozen=True)
class Knobs:
    """The pipeline's model-source and sweep knobs (``[stages.trials.params]``).

    The defaults are the thesis's printed models, which need no artifact (a case run outside
    the pipeline); ``pipelines/thesis.toml`` sets ``feedforward_inverse = "identified"``.

    Parameters
    ----------
    feedforward_inverse : {"identified", "table_2_1", "printed"}
        Which PI model the feedforward inverts (ERRATA 1).
    mpc_model : {"table_3_1", "least_squares", "output_error"}
        Which ARX model the MPC uses (ERRATA 2, 3); without the ``arx_models`` artifact,
        "table_3_1" is the printed Table 3.1.
    mrac_gain_scale : float
        Multiplies Table 5.1's adaptive gain Γ of each reference (1 = as printed).
    """

    feedforward_inverse: str = "table_2_1"
    mpc_model: str = "table_3_1"
    mrac_gain_scale: float = 1.0

    def __post_init__(self) -> None:
        if self.feedforward_inverse not in FEEDFORWARD_SOURCES:
            raise ValueError(
                f"trials.feedforward_inverse: must be one of {FEEDFORWARD_SOURCES}, "
                f"got {self.feedforward_inverse!r}"
            )
        if self.mpc_model not in MPC_MODELS:
            raise ValueError(
                f"trials.mpc_model: must be one of {sorted(MPC_MODELS)}, got {self.mpc_model!r}"
            )
        check_positive(self.mrac_gain_scale, "trials.mrac_gain_scale")


@dataclass(frozen=True)
class BuildContext:
    """Everything a variant's builder takes.

    Parameters
    ----------
    variant : Variant
        The variant being built.
    reference : str
        Reference name ("yd1" .. "yd4").
    limits : CommandLimits
        The rig's command limits (relative to the offset), so that anti-windup and
        saturation-aware states act on the command the rig applies.
    models : mapping
        The decoded artifacts the variant needs (:mod:`workbench.artifact_models`).
    options : dict
        The variant's fixed options merged with the user's (:func:`merge_options`).
    knobs : Knobs
        The pipeline knobs.
    """

    variant: Variant
    reference: str
    limits: CommandLimits
    models: Mapping[str, Any] = field(default_factory=dict)
    options: dict = field(default_factory=dict)
    knobs: Knobs = field(default_factory=Knobs)

    def model(self, name: str) -> Any:
        """The decoded artifact ``name``; ``ValueError`` when the case does not carry it."""
        if name not in self.models:
            raise ValueError(f"{self.variant.key}: needs the {name!r} artifact")
        return self.models[name]


def merge_options(variant: Variant, user: Mapping[str, Any] | None) -> dict:
    """The variant's fixed options with ``user``'s; a user value may not change a fixed one."""
    user = dict(user or {})
    for key, value in user.items():
        if key in variant.options and variant.options[key] != value:
            raise ValueError(f"options: {key} is fixed by the variant {variant.key!r}")
    return dict(variant.options) | user


def _import_builder(spec: str):
    module_name, _, attr = spec.partition(":")
    try:
        return getattr(importlib.import_module(module_name), attr)
    except (ImportError, AttributeError) as exc:
        raise ValueError(f"controller: cannot import builder {spec!r}: {exc}") from None


def build_controller(context: BuildContext) -> Controller:
    """A fresh controller for ``context.variant`` (its ``build`` applied to ``context``)."""
    controller = _import_builder(context.variant.build)(context)
    for attr in ("reset", "step", "describe"):
        if not callable(getattr(controller, attr, None)):
            raise ValueError(f"controller: {context.variant.build} built no {attr}() method")
    return controller


# ---------------------------------------------------------------- the workbench's builders
def _feedforward_source(context: BuildContext) -> dict:
    """FeedforwardParams options for ``knobs.feedforward_inverse`` (ERRATA 1)."""
    src = context.knobs.feedforward_inverse
    if src == "identified":
        return {"model": context.model("pi_model")}
    if src == "printed":
        return {"table": "printed"}
    return {}


def _asymmetric_model(context: BuildContext) -> dict:
    return dict(context.model("asym_pi_model"))


def _feedback_gains(options: dict, default: str = "gain_margin") -> tuple[str, dict]:
    """``(feedback_gains rule, the other options)``; the rule's default is ``default``."""
    rest = dict(options)
    return str(rest.pop("feedback_gains", default)), rest


def _lag(context: BuildContext) -> ARXModel:
    """The identified lag (``lag_model``); without it Table 3.1 (a₂ = −0.01666, ERRATA 2)."""
    if "lag_model" in context.models:
        return context.models["lag_model"]
    return ARXModel.table_3_1(a2_sign=-1)


def _with_feedback(context: BuildContext, feedforward: dict) -> FeedforwardFeedback:
    rule, opts = _feedback_gains(feedforward | context.options)
    ff = FeedforwardParams(**{k: v for k, v in opts.items() if k in _FF_KEYS})
    fb = {k: v for k, v in opts.items() if k not in _FF_KEYS}
    model = ff.model if ff.model is not None else FeedforwardParams().model  # printed: Table 2.1
    pi = feedback_pi_params(rule, model, _lag(context), ff.u_range_V, fb, context.limits)
    return FeedforwardFeedback(FeedforwardFeedbackParams(ff, pi))


def build_feedforward(context: BuildContext) -> FeedforwardInversePI:
    """Inverse-PI feedforward, Eq. (2.1) (§2.3)."""
    opts = {"limits": context.limits} | _feedforward_source(context) | context.options
    return FeedforwardInversePI(FeedforwardParams(**opts))


def build_ff_asym(context: BuildContext) -> FeedforwardInversePI:
    """Feedforward by the asymmetric PI model's numerical inverse (beyond the thesis)."""
    opts = {"limits": context.limits} | _asymmetric_model(context) | context.options
    return FeedforwardInversePI(FeedforwardParams(**opts))


def build_pi(context: BuildContext) -> PIController:
    """PI control, §3.4."""
    return PIController(PIParams(**({"limits": context.limits} | context.options)))


def build_mpc(context: BuildContext) -> MPC:
    """MPC with the ARX model chosen by ``knobs.mpc_model`` (§4.2)."""
    opts: dict = {"limits": context.limits}
    if "arx_models" in context.models:
        label = MPC_MODELS[context.knobs.mpc_model]
        models = context.models["arx_models"]
        if label not in models:
            raise ValueError(f"trials.mpc_model: no ARX model {label!r} in arx_models")
        opts["model"] = models[label]
    elif context.knobs.mpc_model != "table_3_1":
        context.model("arx_models")
    return MPC(MPCParams(**(opts | context.options)))


def build_ampc(context: BuildContext) -> AMPC:
    """Adaptive MPC with RLS (§4.3); N_p is the variant's fixed option."""
    return AMPC(AMPCParams(**({"limits": context.limits} | context.options)))


def build_mrac(context: BuildContext) -> MRACController:
    """MRAC with Table 5.1's settings for the reference (§5.5)."""
    opts = {"limits": context.limits} | context.options
    scale = context.knobs.mrac_gain_scale
    if scale != 1.0 and "gain" not in opts:
        opts["gain"] = table_5_1_settings(context.reference).gain * scale
    return MRACController(table_5_1_settings(context.reference, **opts))


def build_ff_pi(context: BuildContext) -> FeedforwardFeedback:
    """Inverse-PI feedforward + PI feedback (beyond the thesis, §6.3)."""
    return _with_feedback(context, _feedforward_source(context))


def build_ff_asym_pi(context: BuildContext) -> FeedforwardFeedback:
    """Asymmetric-PI feedforward + PI feedback (beyond the thesis)."""
    return _with_feedback(context, _asymmetric_model(context))


# ------------------------------------------------- issue 13: dynamics inversion and learning
#: ZPETCParams fields a user option may set (the rest go to the feedback).
_ZPETC_KEYS = ("zero_radius",)


def _zpetc(context: BuildContext, options: dict) -> ZPETCParams:
    """ZPETC of the identified lag composed with the identified PI inverse, on the limits."""
    ff = {k: v for k, v in options.items() if k in _ZPETC_KEYS}
    return ZPETCParams(
        dynamics=context.model("lag_model"),
        hysteresis=context.model("pi_model"),
        limits=context.limits,
        **ff,
    )


def build_zpetc_ff_pi(context: BuildContext) -> ZPETCFeedforwardPI:
    """ZPETC + inverse-PI feedforward with PI feedback (beyond the thesis, issue 13); the PI's
    gains by ``feedback_gains`` (default "gain_margin", :mod:`.controllers.ff_feedback`)."""
    rule, opts = _feedback_gains(context.options)
    zp = _zpetc(context, opts)
    fb = {k: v for k, v in opts.items() if k not in _ZPETC_KEYS}
    pi = feedback_pi_params(rule, zp.hysteresis, zp.dynamics, None, fb, context.limits)
    return ZPETCFeedforwardPI(ZPETCFeedbackParams(zp, pi))


def build_zpetc_inv_pi(context: BuildContext) -> ZPETCInverseLoopPI:
    """ZPETC feedforward with the PI through the inverse PI model (issue 13); gains by
    :func:`workbench.controllers.ff_feedback.inverse_loop_pi_params`, by default
    ``feedback_gains = "max_integral"`` (MIGO at M_s = 1.7, chosen on the slow rig)."""
    rule, opts = _feedback_gains(context.options, "max_integral")
    zp = _zpetc(context, opts)
    fb = {k: v for k, v in opts.items() if k not in _ZPETC_KEYS}
    pi = inverse_loop_pi_params(rule, zp.dynamics, fb, context.limits)
    return ZPETCInverseLoopPI(ZPETCFeedbackParams(zp, pi))


def build_zpetc_ff_ampc(context: BuildContext) -> ZPETCFeedforwardAMPC:
    """ZPETC + inverse-PI feedforward with AMPC feedback on the deviation (issue 13)."""
    fb = {k: v for k, v in context.options.items() if k not in _ZPETC_KEYS}
    lim = context.limits
    span = lim.u_max_V - lim.u_min_V
    ampc = AMPCParams(**({"limits": CommandLimits(-span, span)} | fb))
    return ZPETCFeedforwardAMPC(ZPETCFeedbackParams(_zpetc(context, context.options), ampc))


#: ``base`` option of the repetitive variant: the base loop it learns through.
REPETITIVE_BASES = ("inverse_loop_pi", "open_loop")


def build_repetitive(context: BuildContext) -> RepetitiveController:
    """Repetitive control, period from the catalogue (issue 13), on the ZPETC feedforward
    with the PI through the inverse (``base = "inverse_loop_pi"``, default; its gains as
    ``zpetc_inv_pi``'s) or on the feedforward alone (``"open_loop"``)."""
    opts = dict(context.options)
    base = opts.pop("base", "inverse_loop_pi")
    if base not in REPETITIVE_BASES:
        raise ValueError(f"base: must be one of {REPETITIVE_BASES}, got {base!r}")
    rc = {k: v for k, v in opts.items() if k not in _ZPETC_KEYS}
    zp = _zpetc(context, opts)
    if base == "inverse_loop_pi":
        rc["base_feedback"] = inverse_loop_pi_params("gain_margin", zp.dynamics, {}, zp.limits)
    period = reference_info(context.reference).period_s
    return RepetitiveController(RepetitiveParams(period, zp, **rc))


def build_ilc(context: BuildContext) -> LearnedFeedforward:
    """Replay of the learning stage's command for the reference, with its status (issue 13)."""
    learned = context.model("learned_feedforward")
    if context.reference not in learned:
        raise ValueError(f"ilc: learned_feedforward has no command for {context.reference!r}")
    cmd = learned[context.reference]
    return LearnedFeedforward(
        LearnedFeedforwardParams(cmd.u_ff_V, context.limits, cmd.status, cmd.reason)
    )


# ------------------------------------------------------------- stand-ins and fused kernels
def stand_in_models() -> dict[str, Any]:
    """Printed-table stand-ins for the artifacts the variants need, for runs without the
    pipeline (tests, benchmarks): Table 2.1 as ``pi_model``; an asymmetric model on Table
    2.1's operators, invertible on the default limits (P'(u) = 0.22 − 0.001 u > 0 below
    220 V); Table 3.1 (a₂ = −0.01666, ERRATA 2) as ``lag_model``; and, as every reference's
    ``learned_feedforward``, a 0 → 5 V ramp over 0.25 s (then held) with status
    "converged". (``arx_models`` is left out: the MPC then uses Table 3.1.)"""
    from workbench.artifact_models import LearnedCommand
    from workbench.hysteresis.asymmetric import AsymmetricPIModel
    from workbench.hysteresis.pi_model import PIModel
    from workbench.reference.catalogue import REFERENCES

    t21 = PIModel.table_2_1()
    asym = AsymmetricPIModel(t21.thresholds, t21.weights, np.array([0.22, -0.0005]))
    return {
        "pi_model": t21,
        "asym_pi_model": {"model": asym, "u_range_V": (-30.0, 120.0)},
        "lag_model": ARXModel.table_3_1(a2_sign=-1),
        "learned_feedforward": {
            r: LearnedCommand(np.linspace(0.0, 5.0, 500), "converged", "") for r in REFERENCES
        },
    }


def kernel_variants() -> tuple[str, ...]:
    """The catalogue's variants whose controller has a compiled step (``fused_kernel``, for
    :mod:`workbench.fused_loop`), each built with :func:`stand_in_models` on y_d1."""
    from workbench.reference.catalogue import VARIANTS

    models = stand_in_models()
    out = []
    for key, v in VARIANTS.items():
        needed = {n: models[n] for n in v.needs if n in models}
        knobs = Knobs(feedforward_inverse="identified")
        ctx = BuildContext(v, "yd1", CommandLimits(), needed, dict(v.options), knobs)
        if callable(getattr(build_controller(ctx), "fused_kernel", None)):
            out.append(key)
    return tuple(out)
