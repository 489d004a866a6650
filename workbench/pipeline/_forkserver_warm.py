"""Imported last in the forkserver (:meth:`.executors.LocalPoolExecutor.prestart`): loads the
machine code numba cached on disk for the kernels of the modules the forkserver imported,
once, so that every worker it forks inherits them instead of loading them itself.

A module run for its side effect, like :mod:`._forkserver_guard`: importing modules is the one
hook the multiprocessing forkserver offers. Only what numba's cache index holds for the
current source is loaded (:func:`warm_cached_kernels`); nothing is compiled here, and any
failure only leaves the loading to the workers.
"""

from workbench.pipeline.warm import warm_cached_kernels

warm_cached_kernels()
