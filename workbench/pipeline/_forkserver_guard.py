"""Imported in the forkserver (``set_forkserver_preload``): it dies with the ``wb`` process.

A module run for its side effect, because preloading modules is the one hook the
multiprocessing forkserver offers; see :func:`workbench.pipeline.shutdown.guard_forkserver`.
"""

from workbench.pipeline.shutdown import guard_forkserver

guard_forkserver()
