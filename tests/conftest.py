"""Shared test setup: the process settings ``wb`` fills in stay within the test that ran it."""

from __future__ import annotations

import os

import pytest

from workbench.cli import ARROW_POOL_VARIABLE, BLAS_THREAD_VARIABLES


@pytest.fixture(autouse=True)
def _wb_process_settings_do_not_leak():
    """``wb``'s ``main`` sets the BLAS thread counts and Arrow's allocator in ``os.environ``
    where unset (``one_blas_thread``, ``system_arrow_allocator``); a test that runs ``main``
    in this process would otherwise leave them to every process the later tests start."""
    names = (*BLAS_THREAD_VARIABLES, ARROW_POOL_VARIABLE)
    saved = {n: os.environ.get(n) for n in names}
    yield
    for name, value in saved.items():
        if value is None:
            os.environ.pop(name, None)
        else:
            os.environ[name] = value
