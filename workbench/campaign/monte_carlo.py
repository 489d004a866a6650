"""Monte-Carlo robustness of the campaign (issue 15, item 2): rigs drawn from distributions.

A Monte-Carlo study runs every controller on every reference of the campaign on ``cases``
simulated rigs, each drawn from stated distributions around the pipeline's rig. The
controllers keep the nominal identified models (the pipeline's ``identify`` artifacts), so
the study measures how a controller designed on the nominal plant copes with a plant that
differs from it. The declaration (``[monte_carlo]`` in a sweep file, parsed by
:func:`parse_monte_carlo`; :mod:`workbench.pipeline.monte_carlo` runs it) names:

- ``cases`` (N) and ``seed``: case ``i`` draws its parameters and its sensor-noise seed from
  ``numpy.random.default_rng([seed, i])``, so a case does not depend on N (a larger study
  re-uses the smaller one's cases);
- ``[monte_carlo.params]``: one distribution per sampled parameter (:data:`DISTRIBUTIONS`),
  every one with stated bounds ``low`` < ``high`` (the normal and the lognormal are truncated
  there by rejection):

  - ``{ dist = "uniform", low, high }``;
  - ``{ dist = "normal", mean, std, low, high }``;
  - ``{ dist = "lognormal", median, sigma, low, high }`` (``sigma`` is the standard
    deviation of the logarithm);

- ``bound_factor`` (default :data:`DEFAULT_BOUND_FACTOR`) or ``bound_percent``: the error
  bound whose probability is reported (:func:`bound_percent`);
- ``models``: ``"nominal"`` (the default: every case's controllers take the pipeline's
  models) or ``"per_case"`` (the stages that identify them run again on each case's rig, in
  the worker; a case then costs an identification, seconds, beside its trials).

The sampled parameters (:data:`DERIVED`, or any float field of
:class:`~workbench.rigs.sim.BenchParams`, drawn as its absolute value):

- ``driver_tau_ms``: the driver's τ = R·C, ms; sets ``driver_R_ohm`` = τ / C (Table 1.1's
  C = 10.8 µF, the rig's ``capacitance_uF``);
- ``hysteresis_scale``: multiplies the play weights (the loop width scales with it: the
  derivation of the rig gives s = 0.78 .. 1.22 for Table 1.1's 12 .. 18 %,
  ``pipelines/sweeps/conclusion_map.toml``); ``a0_um_per_V`` is lowered by what the weights
  gain, so ``a0 + Σw`` (the large-signal slope) stays the rig file's;
- ``creep_scale``: multiplies the creep gains κ_j;
- ``gain_scale``: multiplies ``a0_um_per_V`` and every weight (the actuator's gain ± x %).

Absolute fields are set first, then the scales, in that order.
"""

from __future__ import annotations

import copy
import dataclasses
import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

from workbench.campaign.cases import CampaignCase
from workbench.campaign.runner import run_case
from workbench.reference.catalogue import thesis_cell
from workbench.rigs.loader import RigSpec
from workbench.rigs.sim import BenchParams

__all__ = [
    "DEFAULT_BOUND_FACTOR",
    "DERIVED",
    "DISTRIBUTIONS",
    "Distribution",
    "MonteCarloCase",
    "MonteCarloShared",
    "MonteCarloSpec",
    "bound_percent",
    "meet_probability",
    "parse_monte_carlo",
    "rig_params",
    "run_chunk",
    "sample_cases",
]

#: The distributions of a sampled parameter and the keys each takes (besides low, high).
DISTRIBUTIONS = {"uniform": (), "normal": ("mean", "std"), "lognormal": ("median", "sigma")}
#: Derived parameters: name -> unit (module docstring).
DERIVED = {"driver_tau_ms": "ms", "hysteresis_scale": "-", "creep_scale": "-", "gain_scale": "-"}
#: Default error bound: this factor times the Table 6.1 cell of the controller and
#: reference, the report's "reproduces" band (workbench.report.claims.cell_verdict, ×2).
DEFAULT_BOUND_FACTOR = 2.0
#: Draws a truncated distribution may take per value before the declaration is refused.
_MAX_TRIES = 1000
_KEYS = {
    "cases",
    "seed",
    "controllers",
    "references",
    "params",
    "bound_factor",
    "bound_percent",
    "models",
}
#: Where a case's controllers get their models (module docstring).
MODEL_SOURCES = ("nominal", "per_case")
#: Columns of a result row and their units.
RESULT_UNITS = {
    "case": "-",
    "seed": "-",
    "max_ss_error_percent": "% of amplitude",
    "max_ss_error_um": "um",
    "rms_ss_error_um": "um",
    "bound_percent": "% of amplitude",
    "cpu_s": "s",
}

#: Units of the :func:`meet_probability` columns.
SUMMARY_UNITS = {
    "n_cases": "-",
    "n_ok": "-",
    "median_error_percent": "% of amplitude",
    "p95_error_percent": "% of amplitude",
    "p_meet_bound": "-",
}


def _float_fields() -> set[str]:
    return {f.name for f in dataclasses.fields(BenchParams) if f.type in ("float", float)} - {
        "dt_s"
    }


@dataclass(frozen=True)
class Distribution:
    """One sampled parameter's distribution, truncated to [``low``, ``high``]."""

    key: str
    dist: str
    low: float
    high: float
    a: float = math.nan  # mean (normal) or median (lognormal)
    b: float = math.nan  # std (normal) or sigma of the logarithm (lognormal)

    def draw(self, rng: np.random.Generator) -> float:
        """One value; ``ValueError`` when the bounds reject :data:`_MAX_TRIES` draws."""
        if self.dist == "uniform":
            return float(rng.uniform(self.low, self.high))
        for _ in range(_MAX_TRIES):
            if self.dist == "normal":
                x = float(rng.normal(self.a, self.b))
            else:  # lognormal: ln x ~ N(ln median, sigma^2)
                x = float(math.exp(math.log(self.a) + self.b * rng.standard_normal()))
            if self.low <= x <= self.high:
                return x
        raise ValueError(
            f"monte_carlo.params.{self.key}: the bounds [{self.low:g}, {self.high:g}] reject "
            f"{_MAX_TRIES} draws of the {self.dist}; widen them or move the centre inside"
        )


def _number(where: str, spec: dict, name: str) -> float:
    v = spec.get(name)
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
        raise ValueError(f"{where}: needs a finite number {name} = ..., got {v!r}")
    return float(v)


def parse_distribution(key: str, spec: Any) -> Distribution:
    """``{dist = ..., low, high, ...}`` -> :class:`Distribution`; ``ValueError`` naming the
    problem."""
    where = f"monte_carlo.params.{key}"
    if not isinstance(spec, dict):
        raise ValueError(f"{where}: give a table {{ dist = 'uniform', low = ..., high = ... }}")
    dist = spec.get("dist")
    if dist not in DISTRIBUTIONS:
        raise ValueError(f"{where}: dist must be one of {sorted(DISTRIBUTIONS)}, got {dist!r}")
    allowed = {"dist", "low", "high", *DISTRIBUTIONS[dist]}
    unknown = sorted(set(spec) - allowed)
    if unknown:
        raise ValueError(f"{where}: unknown key(s) {unknown} for {dist} (takes {sorted(allowed)})")
    low, high = _number(where, spec, "low"), _number(where, spec, "high")
    if not low < high:
        raise ValueError(f"{where}: needs low < high, got [{low:g}, {high:g}]")
    a = b = math.nan
    if dist != "uniform":
        a, b = (_number(where, spec, n) for n in DISTRIBUTIONS[dist])
        if b <= 0:
            raise ValueError(f"{where}: {DISTRIBUTIONS[dist][1]} must be > 0, got {b:g}")
        if dist == "lognormal" and (a <= 0 or low < 0):
            raise ValueError(f"{where}: the lognormal needs median > 0 and low >= 0")
    return Distribution(key, dist, low, high, a, b)


@dataclass(frozen=True)
class MonteCarloSpec:
    """A parsed ``[monte_carlo]`` table (module docstring)."""

    cases: int
    seed: int
    params: tuple[Distribution, ...]
    controllers: tuple[str, ...] | None = None
    references: tuple[str, ...] | None = None
    bound_factor: float | None = DEFAULT_BOUND_FACTOR
    bound_percent: float | None = None
    models: str = "nominal"

    def describe(self) -> dict:
        """JSON-ready description (hashed into the sweep's cache keys, stored in metadata)."""
        return {
            "cases": self.cases,
            "seed": self.seed,
            "params": [dataclasses.asdict(d) for d in self.params],
            "controllers": list(self.controllers) if self.controllers else None,
            "references": list(self.references) if self.references else None,
            "bound_factor": self.bound_factor,
            "bound_percent": self.bound_percent,
            "models": self.models,
        }


def _int(where: str, v: Any, minimum: int) -> int:
    if isinstance(v, bool) or not isinstance(v, int) or v < minimum:
        raise ValueError(f"{where}: must be an integer >= {minimum}, got {v!r}")
    return v


def _names(where: str, v: Any) -> tuple[str, ...] | None:
    if v is None:
        return None
    if not isinstance(v, list) or not v or not all(isinstance(x, str) for x in v):
        raise ValueError(f"{where}: give a non-empty list of names, got {v!r}")
    return tuple(v)


def parse_monte_carlo(table: Any) -> MonteCarloSpec:
    """Parse a ``[monte_carlo]`` table; ``ValueError("monte_carlo...: ...")`` on bad input."""
    if not isinstance(table, dict):
        raise ValueError("monte_carlo: must be a table")
    unknown = sorted(set(table) - _KEYS)
    if unknown:
        raise ValueError(f"monte_carlo: unknown key(s) {unknown} (allowed: {sorted(_KEYS)})")
    for k in ("cases", "seed", "params"):
        if k not in table:
            raise ValueError(f"monte_carlo: needs {k} = ... (cases, seed, [monte_carlo.params])")
    cases = _int("monte_carlo.cases", table["cases"], 1)
    seed = _int("monte_carlo.seed", table["seed"], 0)
    params = table["params"]
    if not isinstance(params, dict) or not params:
        raise ValueError("monte_carlo.params: give at least one sampled parameter")
    known = set(DERIVED) | _float_fields()
    for key in params:
        if key not in known:
            raise ValueError(
                f"monte_carlo.params.{key}: unknown parameter (known: {', '.join(DERIVED)} or "
                f"a BenchParams field: {', '.join(sorted(_float_fields()))})"
            )
    if "driver_tau_ms" in params and "driver_R_ohm" in params:
        raise ValueError("monte_carlo.params: give driver_tau_ms or driver_R_ohm, not both")
    if "bound_factor" in table and "bound_percent" in table:
        raise ValueError("monte_carlo: give bound_factor or bound_percent, not both")
    factor, percent = DEFAULT_BOUND_FACTOR, None
    if "bound_percent" in table:
        factor, percent = None, _number("monte_carlo", table, "bound_percent")
        if percent <= 0:
            raise ValueError(f"monte_carlo.bound_percent: must be > 0, got {percent:g}")
    elif "bound_factor" in table:
        factor = _number("monte_carlo", table, "bound_factor")
        if factor <= 0:
            raise ValueError(f"monte_carlo.bound_factor: must be > 0, got {factor:g}")
    models = table.get("models", "nominal")
    if models not in MODEL_SOURCES:
        raise ValueError(f"monte_carlo.models: must be one of {MODEL_SOURCES}, got {models!r}")
    return MonteCarloSpec(
        models=models,
        cases=cases,
        seed=seed,
        params=tuple(parse_distribution(k, v) for k, v in params.items()),
        controllers=_names("monte_carlo.controllers", table.get("controllers")),
        references=_names("monte_carlo.references", table.get("references")),
        bound_factor=factor,
        bound_percent=percent,
    )


def rig_params(base: BenchParams, sampled: dict[str, float]) -> BenchParams:
    """The bench of one case: ``base`` with the ``sampled`` values (module docstring:
    absolute fields first, then ``driver_tau_ms`` and the scales). ``ValueError`` naming the
    field when the result is not a valid bench."""
    fields = {k: v for k, v in sampled.items() if k not in DERIVED}
    p = dataclasses.replace(base, **fields)
    change: dict[str, Any] = {}
    if "driver_tau_ms" in sampled:  # R [ohm] = tau [s] / C [F]
        change["driver_R_ohm"] = sampled["driver_tau_ms"] * 1e-3 / (p.capacitance_uF * 1e-6)
    a0, w = p.a0_um_per_V, np.asarray(p.weights_um_per_V, dtype=float)
    if "hysteresis_scale" in sampled:
        s = sampled["hysteresis_scale"]
        a0, w = a0 - (s - 1.0) * float(w.sum()), w * s
    if "gain_scale" in sampled:
        a0, w = a0 * sampled["gain_scale"], w * sampled["gain_scale"]
    if {"hysteresis_scale", "gain_scale"} & set(sampled):
        change["a0_um_per_V"], change["weights_um_per_V"] = float(a0), tuple(float(x) for x in w)
    if "creep_scale" in sampled:
        change["creep_gains"] = tuple(g * sampled["creep_scale"] for g in p.creep_gains)
    return dataclasses.replace(p, **change) if change else p


@dataclass(frozen=True)
class MonteCarloCase:
    """One sampled rig: its index, its sensor-noise seed, the drawn values by parameter
    key, and its resolved bench."""

    index: int
    seed: int
    sampled: dict
    params: BenchParams


def sample_cases(spec: MonteCarloSpec, base: BenchParams) -> list[MonteCarloCase]:
    """The ``spec.cases`` rigs (module docstring); ``ValueError("monte_carlo case i: ...")``
    when a drawn rig is not a valid bench (e.g. a negative ``a0_um_per_V``)."""
    out = []
    for i in range(spec.cases):
        rng = np.random.default_rng([spec.seed, i])
        sampled = {d.key: d.draw(rng) for d in spec.params}
        seed = int(rng.integers(0, 2**31 - 1))
        try:
            params = rig_params(base, sampled)
        except ValueError as exc:
            raise ValueError(f"monte_carlo case {i}: {exc} (drawn {sampled})") from None
        out.append(MonteCarloCase(i, seed, sampled, params))
    return out


@dataclass(frozen=True)
class MonteCarloShared:
    """What every chunk of a study needs, sent to each worker once: the campaign's cases on
    the nominal rig (controller, reference, models, options, knobs) and that rig."""

    templates: tuple[CampaignCase, ...]
    rig: RigSpec


def _row(mc: MonteCarloCase, metrics: dict, cpu_s: float) -> dict:
    row = {"case": mc.index, "seed": mc.seed} | dict(mc.sampled)
    row.update(
        controller=metrics["controller"],
        reference=metrics["reference"],
        status=metrics["status"],
        reason=metrics.get("reason", ""),
        max_ss_error_percent=float(metrics.get("max_ss_error_percent", math.nan)),
        max_ss_error_um=float(metrics.get("max_ss_error_um", math.nan)),
        rms_ss_error_um=float(metrics.get("rms_ss_error_um", math.nan)),
        cpu_s=cpu_s,
    )
    return row


def run_chunk(shared: MonteCarloShared, chunk: list[MonteCarloCase]) -> pd.DataFrame:
    """Worker: every template case on every rig of ``chunk``, fused loop, no timing pass;
    one row per (case, controller, reference), no traces (:data:`RESULT_UNITS`, the
    sampled keys with the units of :data:`DERIVED` or of the bench field)."""
    rows = []
    for mc in chunk:
        spec = dataclasses.replace(shared.rig, params=mc.params, overrides={})
        t0 = time.process_time()
        prototype = spec.build()  # the bench is built once per rig (its ZOH matrices) ...
        build_s = (time.process_time() - t0) / len(shared.templates)

        def fresh_rig(_case: CampaignCase, rig=prototype):
            return copy.deepcopy(rig)  # ... and each trial gets an unused copy of it

        for template in shared.templates:
            case = dataclasses.replace(template, rig=spec, seed=mc.seed, label="")
            t0 = time.process_time()
            _, metrics = run_case(case, fresh_rig, timing=False)
            rows.append(_row(mc, metrics, build_s + time.process_time() - t0))
    return pd.DataFrame(rows)


def bound_percent(spec: MonteCarloSpec, controller: str, reference: str) -> float:
    """The error bound of a (controller, reference) cell, % of the amplitude:
    ``bound_percent``, else ``bound_factor`` × Table 6.1's printed cell (NaN for a variant
    beyond the thesis, which has no Table 6.1 row)."""
    if spec.bound_percent is not None:
        return float(spec.bound_percent)
    return float(spec.bound_factor) * thesis_cell(controller, reference)


def meet_probability(rows: pd.DataFrame) -> pd.DataFrame:
    """Per (controller, reference): ``n_cases``, ``n_ok``, the median and 95th percentile of
    ``max_ss_error_percent`` over the trials that ran (status "ok"), ``bound_percent`` and
    ``p_meet_bound`` = the fraction of all cases with status "ok" and an error within the
    bound (a diverged or failed trial does not meet it; NaN when there is no bound)."""
    out = []
    for (c, r), g in rows.groupby(["controller", "reference"], sort=False):
        ok = g[g["status"] == "ok"]
        err = ok["max_ss_error_percent"].to_numpy(dtype=float)
        bound = float(g["bound_percent"].iloc[0])
        within = int((err <= bound).sum()) if math.isfinite(bound) else 0
        out.append(
            {
                "controller": c,
                "reference": r,
                "n_cases": len(g),
                "n_ok": len(ok),
                "median_error_percent": float(np.median(err)) if len(err) else math.nan,
                "p95_error_percent": float(np.percentile(err, 95)) if len(err) else math.nan,
                "bound_percent": bound,
                "p_meet_bound": within / len(g) if math.isfinite(bound) else math.nan,
            }
        )
    return pd.DataFrame(out)
