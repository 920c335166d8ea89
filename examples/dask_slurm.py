"""A Dask cluster on SLURM for ``bladeseg sweep --dask-scheduler`` (dask-jobqueue).

dask-jobqueue is not a dependency of bladeseg: ``pip install dask-jobqueue``
on the login node, next to ``pip install 'bladeseg[dask]'`` (the same
environment the jobs will use). Then, in a terminal that stays open (tmux,
screen; the jobs are cancelled when this script ends)::

    python examples/dask_slurm.py          # prints the scheduler's address
    bladeseg sweep --study shallow --seeds 2 --out /shared/sweeps/shallow --dask-scheduler tcp://10.1.2.3:8786

The sweep folder must be on a filesystem the compute nodes share with the
login node, at the same path (docs/sweeps.md, "Executors: local processes and
Dask"). For PBS, ``from dask_jobqueue import PBSCluster`` takes the same
arguments (``resource_spec`` for PBS's own resource line).

One run per worker thread: each run is its own process (Taichi allows one
runtime per process) started by the worker, with ``--threads`` CPU threads.
So a job of CORES cores holds CORES // THREADS single-threaded workers, and
SLURM books all CORES for them (``job_cpu``).
"""
import time

from dask_jobqueue import SLURMCluster

CORES = 32  # CPU cores per job (one node here)
THREADS = 1  # CPU threads per run: bladeseg sweep --threads (1: the most runs per core)
WORKERS = CORES // THREADS  # runs at a time per job
JOBS = 4  # jobs (nodes) to start
WALLTIME = "24:00:00"

cluster = SLURMCluster(
    queue="compute",  # the partition
    account="my-project",
    cores=WORKERS,  # worker threads per job, all runs at a time
    processes=WORKERS,  # one worker process per run: a dying worker takes one run with it
    job_cpu=CORES,  # what SLURM books: every run's threads
    memory="120GB",  # per job; SLURM enforces it on the runs too (Dask's own limit sees only the workers)
    walltime=WALLTIME,
    # retire each worker before the walltime kills it: its run goes back to the scheduler without
    # counting as a failure, and continues from its checkpoint on a worker of another job
    worker_extra_args=["--lifetime", "23h30m", "--lifetime-stagger", "10m"],
    # interface="ib0",  # when the nodes reach the login node only through this interface
)
# JOBS jobs at all times: a job that ends (walltime, retired workers) is replaced by a new one
cluster.adapt(minimum_jobs=JOBS, maximum_jobs=JOBS)
print(cluster.scheduler_address, flush=True)
print(cluster.job_script())

try:
    while True:  # the cluster lives as long as this process
        time.sleep(60)
except KeyboardInterrupt:
    cluster.close()
