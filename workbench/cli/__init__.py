"""The ``wb`` command line. Click commands only: every command calls into the library.

Each command group lives in its own module here; heavy imports happen inside the command
functions so that ``wb --help`` stays fast.
"""

from __future__ import annotations

import importlib

import click

#: command name -> "module:attribute" of a click command, imported on first use.
_COMMANDS: dict[str, str] = {
    "pipeline": "workbench.cli.pipeline:pipeline",
    "status": "workbench.cli.pipeline:status",
    "clean": "workbench.cli.pipeline:clean",
    "sweep": "workbench.cli.pipeline:sweep",
    "report": "workbench.cli.pipeline:report",
    "acquire": "workbench.cli.acquire:acquire",
    "identify": "workbench.cli.identify:identify",
    "rig": "workbench.cli.rig:rig",
    "view": "workbench.cli.view:view",
    "cache": "workbench.cli.cache:cache",
}


class _LazyGroup(click.Group):
    """A click group whose subcommands are imported only when they are used."""

    def list_commands(self, ctx: click.Context) -> list[str]:
        return sorted(_COMMANDS)

    def get_command(self, ctx: click.Context, cmd_name: str) -> click.Command | None:
        target = _COMMANDS.get(cmd_name)
        if target is None:
            return None
        module_name, attr = target.split(":")
        try:
            module = importlib.import_module(module_name)
        except ModuleNotFoundError as exc:  # a command whose module is not built yet
            if exc.name == module_name:
                return None
            raise
        return getattr(module, attr)


@click.group(cls=_LazyGroup, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="piezo-workbench")
def main() -> None:
    """Piezo-actuator control workbench.

    Reproduces the thesis "Precision Control of Piezo Electric Actuator" (Tran Vu Minh, 2015):
    PI hysteresis model and inverse, ARX model, pseudo Bouc-Wen model, and the five
    controllers of Table 6.1, on a simulated PFT-1110 bench by default.

    Start with `wb pipeline all`.
    """
