"""``--set key=value`` overrides, type-checked against the values already in the TOML.

Keys
----
``<stage>.<param>[.<sub>...]``
    A parameter in ``[stages.<stage>.params]`` (nested tables by dots), e.g.
    ``trials.mrac_gain_scale=2``.
``<stage>.seed``
    The stage's seed (when the stage has no parameter called ``seed``).
``pipeline.seed``
    The pipeline-wide default seed.

Only keys that already exist can be set, and the new value must have the type of the old
one (an int is accepted for a float; a list is checked element by element). Anything else is
a :class:`~workbench.pipeline.errors.ConfigError` whose message names the key.
"""

from __future__ import annotations

import difflib
import tomllib
from collections.abc import Iterable
from typing import Any

from .errors import ConfigError


def split_override(text: str) -> tuple[str, str]:
    """Split ``"key=value"``; raise :class:`ConfigError` if there is no ``=`` or no key."""
    if "=" not in text:
        raise ConfigError(f"--set {text!r}: expected key=value, e.g. trials.mrac_gain_scale=2")
    key, value = text.split("=", 1)
    key = key.strip()
    if not key or any(not p for p in key.split(".")):
        raise ConfigError(f"--set {text!r}: empty key or key part")
    return key, value.strip()


def _type_name(v: Any) -> str:
    names = {bool: "a boolean", int: "an integer", float: "a float", str: "a string"}
    return names.get(type(v), f"a {type(v).__name__}")


def _toml_value(text: str) -> Any:
    return tomllib.loads(f"v = {text}")["v"]


def convert(key: str, text: str, current: Any) -> Any:
    """Convert ``text`` to the type of ``current`` (the value in the TOML) or raise.

    Parameters
    ----------
    key : str
        For the error message.
    text : str
        The value as typed on the command line.
    current : Any
        The existing value; its type is the expected type.
    """

    def bad(extra: str = "") -> ConfigError:
        return ConfigError(
            f"--set {key}: expects {_type_name(current)} (current value {current!r}),"
            f" got {text!r}{extra}"
        )

    if isinstance(current, bool):
        low = text.lower()
        if low in ("true", "yes", "on", "1"):
            return True
        if low in ("false", "no", "off", "0"):
            return False
        raise bad()
    if isinstance(current, int):
        try:
            v = _toml_value(text)
        except tomllib.TOMLDecodeError:
            raise bad() from None
        if isinstance(v, bool) or not isinstance(v, int):
            raise bad()
        return v
    if isinstance(current, float):
        if text.lower() in ("true", "false"):
            raise bad()
        try:
            return float(text.replace("_", ""))
        except ValueError:
            raise bad() from None
    if isinstance(current, str):
        if len(text) >= 2 and text[0] == text[-1] and text[0] in "'\"":
            return text[1:-1]
        return text
    if isinstance(current, list):
        body = text if text.startswith("[") else f"[{text}]"
        try:
            v = _toml_value(body)
        except tomllib.TOMLDecodeError:
            if current and isinstance(current[0], str):
                v = [s.strip() for s in text.strip("[]").split(",") if s.strip()]
            else:
                raise bad(" (write a list as [a, b, c])") from None
        if current:
            proto = current[0]
            return [convert(f"{key}[{i}]", _repr_toml(x), proto) for i, x in enumerate(v)]
        return v
    if isinstance(current, dict):
        raise ConfigError(
            f"--set {key}: is a table, not a value; set one of its keys:"
            f" {', '.join(f'{key}.{k}' for k in current)}"
        )
    raise bad()


def _repr_toml(x: Any) -> str:
    if isinstance(x, bool):
        return "true" if x else "false"
    if isinstance(x, str):
        return x
    return repr(x)


def suggest(word: str, options: Iterable[str]) -> str:
    """The tail of an "unknown name" message: the known names and the closest to ``word``,
    e.g. ``" (known: identify, trials); did you mean 'trials'?"``."""
    options = list(options)
    close = difflib.get_close_matches(word, options, n=1)
    hint = f"; did you mean {close[0]!r}?" if close else ""
    listing = ", ".join(sorted(options)) if options else "(none)"
    return f" (known: {listing}){hint}"


def _locate(raw: dict[str, Any], key: str) -> tuple[dict[str, Any], str, Any]:
    """Return (container, last key, current value) for an override key, or raise."""
    parts = key.split(".")
    stages = raw.get("stages", {})
    if parts[0] == "pipeline":
        head = raw.setdefault("pipeline", {})
        if len(parts) != 2 or parts[1] != "seed":
            raise ConfigError(f"--set {key}: only pipeline.seed can be set in [pipeline]")
        return head, "seed", head.get("seed", 0)
    stage = parts[0]
    if stage not in stages:
        raise ConfigError(f"--set {key}: unknown stage {stage!r}" + suggest(stage, stages))
    if len(parts) == 1:
        raise ConfigError(f"--set {key}: name a parameter, e.g. {stage}.<param>=value")
    body = stages[stage]
    params = body.setdefault("params", {})
    if len(parts) == 2 and parts[1] == "seed" and "seed" not in params:
        return body, "seed", body.get("seed", raw.get("pipeline", {}).get("seed", 0))
    node: Any = params
    path = stage
    for p in parts[1:-1]:
        if not isinstance(node, dict) or p not in node:
            raise ConfigError(f"--set {key}: unknown parameter {path}.{p}" + suggest(p, node or {}))
        node = node[p]
        path = f"{path}.{p}"
        if not isinstance(node, dict):
            raise ConfigError(f"--set {key}: {path} is a value, not a table")
    last = parts[-1]
    if last not in node:
        raise ConfigError(f"--set {key}: unknown parameter {path}.{last}" + suggest(last, node))
    return node, last, node[last]


def apply_overrides(raw: dict[str, Any], overrides: Iterable[str]) -> dict[str, Any]:
    """Apply ``--set`` strings to a parsed TOML mapping (in place) and return it.

    Raises
    ------
    ConfigError
        Unknown key (with the known keys and a close match), or a value of the wrong type.
    """
    for text in overrides:
        key, value = split_override(text)
        container, last, current = _locate(raw, key)
        container[last] = convert(key, value, current)
    return raw


def lookup(raw: dict[str, Any], key: str) -> Any:
    """Current value of an override key (used by sweeps to type the grid values)."""
    return _locate(raw, key)[2]
