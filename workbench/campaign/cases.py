"""A campaign case: one (controller variant, reference) trial as plain, picklable data.

A case is never a live controller or rig: the pipeline's trials stage sends cases to its
executor and each worker builds its own rig and controller (:func:`workbench.campaign.run_case`).
The rig travels as a resolved :class:`~workbench.rigs.loader.RigSpec` (the file is read once),
the models the variant needs as decoded objects (:mod:`workbench.campaign.variants`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

from workbench.campaign.variants import Knobs
from workbench.reference.catalogue import REFERENCES, Variant, thesis_variants, variant
from workbench.rigs.loader import RigSpec
from workbench.trial_metrics import DEFAULT_STEADY_STATE_START_S
from workbench.validation import check_int, check_positive

__all__ = ["CampaignCase", "thesis_campaign"]


@dataclass(frozen=True)
class CampaignCase:
    """One (controller variant, reference) trial.

    Parameters
    ----------
    controller : str
        Variant key (:data:`workbench.reference.catalogue.VARIANTS`, or the key of an external
        variant given in ``variant``), or an external factory ``"package.module:Factory"``.
    reference : str
        "yd1" .. "yd4" (§2.4, :data:`workbench.reference.catalogue.REFERENCES`).
    duration_s : float
        Trial length, s (default 10 s; the thesis does not state it).
    dt_s : float
        Sampling period, s (0.0005 s, §2.4).
    seed : int
        Rig noise seed.
    rig : RigSpec or None
        The resolved rig file (:func:`workbench.rigs.load_rig_spec`); ``None`` = the default
        simulated bench ``hw/pft1110-sim.toml``.
    options : dict
        User options of the controller (plain values), merged over the variant's fixed
        options, e.g. ``{"kp": 100.0}`` for "pi" or ``{"a_m": 0.0}`` for "mrac".
    models : dict
        The decoded artifacts the variant needs (``"pi_model"`` -> PIModel, ...).
    knobs : Knobs
        The pipeline's model-source and sweep knobs.
    variant : Variant or None
        The variant; ``None`` = looked up from ``controller`` (:func:`catalogue.variant`).
    python_path : tuple of str
        Directories put on ``sys.path`` before an external variant is imported (in workers
        too).
    stop_on_saturation_s : float
        Passed to :func:`workbench.trials.run_trial`.
    steady_state_start_s : float
        Passed to :func:`workbench.trial_metrics.trial_metrics`.
    label : str
        Extra tag for the case id (e.g. "unstable").
    timed : bool
        Whether the trial gets the §4.4 timing pass (``compute_ns`` around
        ``controller.step``; :func:`workbench.trials.run_trial`'s ``timing``). The trials stage
        times one case per variant and the cases the thesis's compute-time figures show
        (:func:`workbench.campaign.timing.select_timed`); the others run the fused loop alone
        and their compute time is "not measured". Default True.
    """

    controller: str
    reference: str
    duration_s: float = 10.0
    dt_s: float = 0.0005
    seed: int = 0
    rig: RigSpec | None = None
    options: dict = field(default_factory=dict)
    models: dict = field(default_factory=dict)
    knobs: Knobs = field(default_factory=Knobs)
    variant: Variant | None = None
    python_path: tuple[str, ...] = ()
    stop_on_saturation_s: float = 0.5
    steady_state_start_s: float = DEFAULT_STEADY_STATE_START_S
    label: str = ""
    timed: bool = True

    def __post_init__(self) -> None:
        if self.reference not in REFERENCES:
            raise ValueError(
                f"reference: must be one of {sorted(REFERENCES)}, got {self.reference!r}"
            )
        check_positive(self.duration_s, "duration_s")
        check_positive(self.dt_s, "dt_s")
        check_int(self.seed, "seed", minimum=0)
        check_positive(self.stop_on_saturation_s, "stop_on_saturation_s")
        check_positive(self.steady_state_start_s, "steady_state_start_s", allow_zero=True)
        if not isinstance(self.timed, bool):
            raise ValueError(f"timed: must be a bool, got {type(self.timed).__name__}")
        for name in ("options", "models"):
            value = getattr(self, name)
            if not isinstance(value, dict):
                raise ValueError(f"{name}: must be a dict, got {type(value).__name__}")
            object.__setattr__(self, name, dict(value))
        if self.rig is not None and not isinstance(self.rig, RigSpec):
            raise ValueError(f"rig: must be a RigSpec or None, got {type(self.rig).__name__}")
        if not isinstance(self.knobs, Knobs):
            raise ValueError(f"knobs: must be a Knobs, got {type(self.knobs).__name__}")
        object.__setattr__(self, "python_path", tuple(str(p) for p in self.python_path))
        if self.variant is None:
            object.__setattr__(self, "variant", variant(self.controller))
        if not isinstance(self.variant, Variant):
            raise ValueError(f"variant: must be a Variant, got {type(self.variant).__name__}")
        object.__setattr__(self, "controller", self.variant.key)

    @property
    def case_id(self) -> str:
        """``"<controller>-<reference>"`` plus ``-<label>`` when labelled."""
        base = f"{self.controller}-{self.reference}"
        return f"{base}-{self.label}" if self.label else base

    def to_dict(self) -> dict:
        """Plain dict of the case (model objects kept; see :meth:`to_json_dict`)."""
        return {f: getattr(self, f) for f in self.__dataclass_fields__}

    def to_json_dict(self) -> dict:
        """Like :meth:`to_dict` with every value JSON-ready (objects as their repr)."""
        d = {
            "controller": self.controller,
            "reference": self.reference,
            "duration_s": self.duration_s,
            "dt_s": self.dt_s,
            "seed": self.seed,
            "rig": self.rig.source if self.rig is not None else None,
            "rig_overrides": _json_value(self.rig.overrides) if self.rig is not None else {},
            "options": _json_value(self.options),
            "models": sorted(self.models),
            "knobs": asdict(self.knobs),
            "variant": self.variant.to_dict(),
            "stop_on_saturation_s": self.stop_on_saturation_s,
            "steady_state_start_s": self.steady_state_start_s,
            "label": self.label,
            "timed": self.timed,
        }
        return d

    @classmethod
    def from_dict(cls, d: dict) -> CampaignCase:
        """Inverse of :meth:`to_dict`."""
        return cls(**d)


def _json_value(v: Any) -> Any:
    if v is None or isinstance(v, bool | int | float | str):
        return v
    if isinstance(v, list | tuple):
        return [_json_value(x) for x in v]
    if isinstance(v, dict):
        return {str(k): _json_value(x) for k, x in v.items()}
    return repr(v)


def thesis_campaign(
    *,
    duration_s: float = 10.0,
    seed: int = 0,
    rig: RigSpec | None = None,
    controllers: Sequence[str] | None = None,
    references: Sequence[str] | None = None,
) -> list[CampaignCase]:
    """The Table 6.1 campaign: the thesis's six variants × four references, thesis settings.

    Parameters
    ----------
    duration_s : float
        Trial length, s (default 10 s).
    seed : int
        Rig noise seed shared by all cases.
    rig : RigSpec or None
        The rig; default the simulated bench.
    controllers, references : sequence of str, optional
        Subsets (default all six thesis variants and all four references).
    """
    ctrls = list(thesis_variants()) if controllers is None else list(controllers)
    refs = list(REFERENCES) if references is None else list(references)
    return [
        CampaignCase(c, r, duration_s=duration_s, seed=seed, rig=rig) for c in ctrls for r in refs
    ]
