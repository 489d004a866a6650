"""A rig made of a model: any per-sample model stepper behind the :class:`Rig` protocol.

The thesis checks its MRAC on the model (5.10) itself (§5.4). Wrapping a model stepper as a
rig lets the same trial runner and controller objects run on a model plant, on the simulated
bench, on the network rig or on a replay (ARCHITECTURE: controllers never learn which rig
they drive).

A rig file of ``kind = "model"`` describes such a plant: a fitted hysteresis model followed
by a first-order lag, with sensor noise (``wb identify --rig-out``, docs/measured-data.md).
:func:`rig_from_toml` builds the :class:`ModelRig`; :func:`write_rig_toml` writes the file.

.. code-block:: toml

    kind = "model"
    name = "twin of rec.csv"
    dt_s = 0.0002
    [hysteresis]            # "pi": Eq. (1.10) + bias; "asym_pi": workbench.hysteresis.asymmetric
    type = "pi"
    thresholds_V = [...]
    weights_um_per_V = [...]
    A_um_per_V = 0.054      # "asym_pi": poly = [c1, c2, ...] and u_range_V = [lo, hi]
    bias_um = 0.09
    [dynamics]              # y(k) = pole y(k-1) + (1 - pole) h(k); pole = 0: none
    type = "first_order_lag"
    pole = 0.0166
    [noise]
    sensor_rms_um = 0.005   # white, added to every reading
    [limits]                # absolute drive limits and offset of the bench, V
    v_min_V = -150.0
    v_max_V = 150.0
    offset_V = 0.0
"""

from __future__ import annotations

import math
import os
import tomllib
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from workbench.rigs.limits import limit_drive
from workbench.rigs.protocol import StepRecord, VoltageLimits, check_command
from workbench.validation import check_finite_scalar, check_positive

#: Limits for a pure model plant, which has no driver: effectively unlimited, offset 0 V.
UNLIMITED = VoltageLimits(v_min_V=-1e9, v_max_V=1e9, offset_V=0.0)


class ModelRig:
    """Run a model stepper (``reset(...)``, ``step(u) -> y``) as a rig.

    Parameters
    ----------
    stepper : object
        A per-sample model, e.g. :class:`workbench.hysteresis.bouc_wen.PseudoBoucWenStepper`
        or :class:`workbench.hysteresis.pi_model.PIStepper`. Its ``reset()`` is called with no
        arguments, so it must restore its own initial state.
    dt_s : float
        Sample period, s.
    y0_um : float
        The first measurement returned by :meth:`reset` (the model's initial output), µm.
    limits : VoltageLimits
        Limits applied to the command before it reaches the model, range and slew rate, as at
        the simulated bench (:func:`workbench.rigs.limits.limit_drive`; default none: a model
        plant has no driver; the offset is 0 V so the command is the model input).
    name : str
        Label for :meth:`describe`.
    noise_rms_um : float, default 0.0
        White sensor noise added to every reading, µm, drawn from
        ``numpy.random.default_rng(seed)`` after each :meth:`reset` (0: none, nothing drawn).
    """

    def __init__(
        self,
        stepper: Any,
        dt_s: float,
        y0_um: float = 0.0,
        limits: VoltageLimits = UNLIMITED,
        name: str = "model",
        noise_rms_um: float = 0.0,
    ) -> None:
        for attr in ("reset", "step"):
            if not callable(getattr(stepper, attr, None)):
                raise ValueError(f"stepper: must have a callable {attr}()")
        if not isinstance(limits, VoltageLimits):
            raise ValueError("limits: must be a VoltageLimits")
        self.stepper = stepper
        self.dt_s = check_positive(dt_s, "dt_s")
        self.y0_um = check_finite_scalar(y0_um, "y0_um")
        self.limits = limits
        self.name = str(name)
        self.noise_rms_um = check_finite_scalar(noise_rms_um, "noise_rms_um")
        if self.noise_rms_um < 0:
            raise ValueError(f"noise_rms_um: must be >= 0, got {noise_rms_um}")
        self._rng = np.random.default_rng(0)
        self._last = StepRecord(0.0, limits.offset_V, False, False)

    def _noise(self) -> float:
        return float(self._rng.normal(0.0, self.noise_rms_um)) if self.noise_rms_um > 0 else 0.0

    def reset(self, seed: int | None = None) -> float:
        """Reset the model and reseed the sensor noise (``seed`` None: 0)."""
        self.stepper.reset()
        self._rng = np.random.default_rng(0 if seed is None else seed)
        self._last = StepRecord(0.0, self.limits.offset_V, False, False)
        return self.y0_um + self._noise()

    def step(self, u_V: float) -> float:
        """Apply ``u_V`` (clipped to the limits) to the model; return its next output."""
        u = check_command(u_V)
        lim = self.limits
        max_dv = lim.slew_V_per_s * self.dt_s
        v, clipped = limit_drive(
            u, self._last.v_abs_V, lim.offset_V, lim.v_min_V, lim.v_max_V, max_dv, 0.0
        )
        v = float(v)
        self._last = StepRecord(u, v, bool(clipped), False)
        y = float(self.stepper.step(v - lim.offset_V))
        if not math.isfinite(y):
            raise ValueError(f"stepper: model output is not finite ({y})")
        return y + self._noise() if self.noise_rms_um > 0 else y

    def close(self) -> None:
        """Nothing to release."""

    @property
    def last_step(self) -> StepRecord:
        """What the rig did with the last command."""
        return self._last

    def describe(self) -> dict:
        """Metadata for artifacts."""
        return {
            "kind": "model",
            "name": self.name,
            "dt_s": self.dt_s,
            "stepper": type(self.stepper).__name__,
            "limits": self.limits.to_dict(),
        } | ({"noise_rms_um": self.noise_rms_um} if self.noise_rms_um > 0 else {})


class LaggedHysteresis:
    """A hysteresis stepper followed by the lag y(k) = pole y(k−1) + (1 − pole) h(k).

    The lag starts settled at the hysteresis output for u = 0 from its initial state.
    """

    def __init__(self, hysteresis: Any, pole: float) -> None:
        pole = check_finite_scalar(pole, "pole")
        if not 0.0 <= pole < 1.0:
            raise ValueError(f"pole: must lie in [0, 1) for a stable lag, got {pole}")
        self.hysteresis = hysteresis
        self.pole = pole
        self.reset()

    def reset(self) -> None:
        """Back to the initial operator states, the lag settled."""
        self.hysteresis.reset()
        self.y = self.rest_output()

    def rest_output(self) -> float:
        """Output at rest (u = 0 from the initial state), µm; the first reading."""
        h = float(self.hysteresis.step(0.0))
        self.hysteresis.reset()
        return h

    def step(self, u: float) -> float:
        """Advance one sample with the model input ``u`` (V); return y (µm)."""
        h = float(self.hysteresis.step(u))
        self.y = self.pole * self.y + (1.0 - self.pole) * h
        return self.y


#: Keys :func:`rig_from_toml` accepts in ``overrides``.
OVERRIDE_KEYS = ("sensor_noise_um", "sensor_noise_scale", "dt_s")


def resample_pole(pole: float, dt_s: float, new_dt_s: float) -> float:
    """The lag's pole at another sample period, same time constant: ``pole ** (new/old)``."""
    return float(pole ** (new_dt_s / dt_s)) if pole > 0 else 0.0


def _section(doc: dict, key: str, where: str) -> dict:
    value = doc.get(key)
    if not isinstance(value, dict):
        raise ValueError(f"{where}: missing table [{key}]")
    return value


def _hysteresis_stepper(h: dict, where: str) -> Any:
    kind = h.get("type")
    try:
        r = np.asarray(h["thresholds_V"], dtype=float)
        mu = np.asarray(h["weights_um_per_V"], dtype=float)
        bias = float(h.get("bias_um", 0.0))
        if kind == "pi":
            from workbench.hysteresis.pi_model import PIModel, PIStepper

            return PIStepper(PIModel(r, mu, float(h["A_um_per_V"]), bias))
        if kind == "asym_pi":
            from workbench.hysteresis.asymmetric import AsymmetricPIModel, AsymmetricPIStepper

            model = AsymmetricPIModel(
                r, mu, np.asarray(h["poly"], dtype=float), bias, tuple(h["u_range_V"])
            )
            return AsymmetricPIStepper(model)
    except KeyError as exc:
        raise ValueError(f"{where}: [hysteresis] needs {exc.args[0]!r}") from None
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{where}: [hysteresis] {exc}") from None
    raise ValueError(f"{where}: [hysteresis] type must be 'pi' or 'asym_pi', got {kind!r}")


def rig_from_toml(path: str | Path, overrides: Mapping[str, Any] | None = None) -> ModelRig:
    """Build the :class:`ModelRig` of a ``kind = "model"`` rig file (module docstring).

    Parameters
    ----------
    path : path-like
        The rig file.
    overrides : mapping, optional
        ``sensor_noise_um`` (replaces the file's noise level, µm), ``sensor_noise_scale``
        (multiplies it), ``dt_s`` (another sample period, s: the hysteresis is rate
        independent, the lag keeps its time constant by :func:`resample_pole`, the noise
        stays per reading); nothing else.

    Raises
    ------
    ValueError
        One line naming the file and the problem: unreadable, not TOML, not ``kind =
        "model"``, a missing or bad table or value, an unknown override.
    """
    p = Path(path)
    where = f"rig: {p.name}"
    try:
        doc = tomllib.loads(p.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ValueError(f"{where}: file not found") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ValueError(f"{where}: cannot read: {exc}") from None
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"{where}: not valid TOML: {exc}") from None
    if doc.get("kind") != "model":
        raise ValueError(f"{where}: kind must be 'model', got {doc.get('kind')!r}")
    extra = sorted(set(overrides or {}) - set(OVERRIDE_KEYS))
    if extra:
        raise ValueError(f"overrides: unknown key(s) {extra} (accepted: {list(OVERRIDE_KEYS)})")
    hyst = _hysteresis_stepper(_section(doc, "hysteresis", where), where)
    dyn = _section(doc, "dynamics", where)
    if dyn.get("type") != "first_order_lag":
        raise ValueError(f"{where}: [dynamics] type must be 'first_order_lag'")
    lim = _section(doc, "limits", where)
    try:
        ov = dict(overrides or {})
        dt = float(doc["dt_s"])
        pole = float(dyn.get("pole", 0.0))
        if "dt_s" in ov:
            new_dt = check_positive(ov["dt_s"], "dt_s")
            pole, dt = resample_pole(pole, check_positive(dt, "dt_s"), new_dt), new_dt
        stepper = LaggedHysteresis(hyst, pole)
        limits = VoltageLimits(
            v_min_V=float(lim["v_min_V"]),
            v_max_V=float(lim["v_max_V"]),
            offset_V=float(lim["offset_V"]),
        )
        noise = float(_section(doc, "noise", where).get("sensor_rms_um", 0.0))
        if "sensor_noise_um" in ov:
            noise = float(ov["sensor_noise_um"])
        if "sensor_noise_scale" in ov:
            noise *= float(ov["sensor_noise_scale"])
        return ModelRig(
            stepper,
            dt_s=dt,
            y0_um=stepper.rest_output(),
            limits=limits,
            name=str(doc.get("name", p.stem)),
            noise_rms_um=noise,
        )
    except KeyError as exc:
        raise ValueError(f"{where}: missing {exc.args[0]!r}") from None
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{where}: {exc}") from None


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int | float):
        f = float(v)
        if not math.isfinite(f):
            raise ValueError(f"rig: value {v!r} is not finite")
        return repr(f)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, list | tuple):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise ValueError(f"rig: cannot write {type(v).__name__} to TOML")


def write_rig_toml(path: str | Path, spec: Mapping[str, Any]) -> None:
    """Write a rig description (top-level scalars, then one level of tables) atomically
    (a temporary file in the same directory, then ``os.replace``)."""
    lines = ["# A model rig written by `wb identify --rig-out` (docs/measured-data.md)."]
    tables = {k: v for k, v in spec.items() if isinstance(v, Mapping)}
    lines += [f"{k} = {_toml_value(v)}" for k, v in spec.items() if k not in tables]
    for name, table in tables.items():
        lines.append(f"\n[{name}]")
        lines += [f"{k} = {_toml_value(v)}" for k, v in table.items()]
    text = "\n".join(lines) + "\n"
    tomllib.loads(text)  # what is written must read back
    dst = Path(path)
    tmp = dst.with_name(f".{dst.name}.{os.getpid()}.tmp")
    try:
        tmp.write_text(text, encoding="utf-8")
        os.replace(tmp, dst)
    finally:
        tmp.unlink(missing_ok=True)
