"""Exceptions of the pipeline engine; the CLI turns each into one line and an exit code."""

from __future__ import annotations


class PipelineError(Exception):
    """Base class. ``exit_code`` is what ``wb`` returns when this reaches the command line."""

    exit_code = 1


class ConfigError(PipelineError, ValueError):
    """The declaration or an override is wrong (unknown key, wrong type, broken wiring)."""

    exit_code = 2


class StageError(PipelineError):
    """A stage function raised. ``stage`` names it; ``cause`` is the original exception."""

    exit_code = 1

    def __init__(self, stage: str, cause: BaseException):
        self.stage = stage
        self.cause = cause
        kind = type(cause).__name__
        text = str(cause).strip().splitlines()[0] if str(cause).strip() else kind
        label = "bad input" if isinstance(cause, ValueError) else kind
        super().__init__(f"stage '{stage}' failed ({label}): {text}")


class MissingInputError(PipelineError):
    """A stage was asked to run from cached artifacts that are missing or damaged."""

    exit_code = 1


class LockTimeout(PipelineError):
    """Another run holds the pipeline's run lock and did not release it in time."""

    exit_code = 3


class StoreError(PipelineError):
    """An artifact, a tracked file or the manifest could not be written (a full disk, a
    read-only directory, a file-size limit). The previous state is kept."""

    exit_code = 1


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised in the main thread so that it unwinds like Ctrl-C: the run lock is
    released and temporary files are removed (see :mod:`workbench.pipeline.shutdown`)."""
