"""Build a throw-away toy project (the toy TOML in a temp dir) for engine tests."""

from __future__ import annotations

import io
import os
import subprocess
import sys
import tomllib
from pathlib import Path

from workbench.pipeline import Reporter, Runner, load_pipeline

TOY_TOML = Path(__file__).with_name("toy.toml")
#: The file the toy's ``make.rig`` path parameter names (written into every toy project).
TOY_RIG = "# toy rig\nnoise = 1.0\n"


def toml_dumps(d: dict, prefix: str = "") -> str:
    """Minimal TOML writer for the toy declaration (tables, scalars, lists, inline tables)."""

    def value(v):
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, str):
            return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
        if isinstance(v, (int, float)):
            return repr(v)
        if isinstance(v, list):
            return "[" + ", ".join(value(x) for x in v) + "]"
        if isinstance(v, dict):
            return "{ " + ", ".join(f"{k} = {value(x)}" for k, x in v.items()) + " }"
        raise TypeError(v)

    inline = prefix.endswith(".params")  # nested params tables are written inline
    lines, tables = [], []
    for k, v in d.items():
        if isinstance(v, dict) and not inline:
            tables.append((k, v))
        else:
            lines.append(f"{k} = {value(v)}")
    out = f"[{prefix}]\n" if prefix else ""
    out += "".join(line + "\n" for line in lines)
    for k, v in tables:
        out += toml_dumps(v, f"{prefix}.{k}" if prefix else k)
    return out


def run_wb(cwd: Path, *args: str, timeout: float = 60, env=None, pythonpath=(), **popen):
    """Run the real ``wb`` console entry point in a subprocess in ``cwd``.

    ``env`` adds environment variables; ``pythonpath`` puts directories first on the
    child's ``sys.path`` (after them come ``cwd`` and this interpreter's ``sys.path``, so the
    child runs this checkout and finds ``pipeline_toy``); ``background=True`` returns the
    running ``Popen``; other keywords go to ``subprocess``.
    """
    cmd = [sys.executable, "-c", "from workbench.cli import main; main()", *args]
    path = [*map(str, pythonpath), str(cwd), *sys.path]
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(path), **(env or {})}
    env.pop("WB_DEBUG", None)
    if popen.pop("background", False):
        return subprocess.Popen(
            cmd,
            cwd=cwd,
            env=env,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            **popen,
        )
    return subprocess.run(
        cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout, **popen
    )


class ToyProject:
    """A toy pipeline in ``root`` with helpers to edit it and run it in-process or as ``wb``."""

    def __init__(self, root: Path, raw: dict | None = None):
        self.root = Path(root)
        self.root.mkdir(parents=True, exist_ok=True)
        self.config = self.root / "toy.toml"
        self.raw = raw if raw is not None else tomllib.loads(TOY_TOML.read_text())
        (self.root / "toy-rig.toml").write_text(TOY_RIG)
        self.save()

    def save(self) -> None:
        self.config.write_text(toml_dumps(self.raw))
        assert tomllib.loads(self.config.read_text()) == self.raw

    @property
    def data(self) -> Path:
        return self.root / "data" / "toy"

    def artifact(self, stage: str, name: str) -> Path:
        return self.data / stage / f"{name}.parquet"

    def pipeline(self, overrides=()):
        return load_pipeline(self.config, overrides)

    def run(self, targets=("all",), overrides=(), executor=None, force=(), only=False, **kw):
        """Run in-process; returns (RunResult, printed text)."""
        out = io.StringIO()
        runner = Runner(self.pipeline(overrides), executor, Reporter(stream=out, live=False), **kw)
        res = runner.run(targets, force, only)
        return res, out.getvalue()

    def status(self, overrides=()):
        return {s.name: s for s in Runner(self.pipeline(overrides)).status()}

    def wb(self, *args: str, **kw):
        """Run the real ``wb`` in a subprocess in this project (see :func:`run_wb`)."""
        return run_wb(self.root, *args, **kw)

    def parquet_bytes(self) -> dict[str, bytes]:
        return {
            str(p.relative_to(self.data)): p.read_bytes()
            for p in sorted(self.data.rglob("*.parquet"))
        }
