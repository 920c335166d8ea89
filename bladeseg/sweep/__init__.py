"""Sweeps: many runs of cases and seeds, each its own process, on local
processes or a Dask cluster, and the study's results gathered from them.

* :mod:`~bladeseg.sweep.plan`: the plan (``sweep.toml``): which runs, with which scene.
* :mod:`~bladeseg.sweep.status`: the status table (``status.csv``) that survives kills.
* :mod:`~bladeseg.sweep.task`: one run as a subprocess (run, or resume from its checkpoint).
* :mod:`~bladeseg.sweep.executors`: local processes and Dask distributed.
* :mod:`~bladeseg.sweep.collect`: the table of every case and the study's figures.
"""
