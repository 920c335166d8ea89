"""What the flow recorders cost: the wall time of demo passes with and without
them, measured paired.

``python -m bladeseg.studies.recorder_cost [--pairs 3] [--passes 3]`` settles
the demo (cached), then alternates runs of ``--passes`` passes from the same
settled bed without any recorder (``[record]`` all off) and with recorders
(``--with demo``: the demo's own ``[record]`` table; ``--with all``: every
in-pass recorder on every timed pass, the worst pass the demo has), in one
process (one Taichi runtime, compiled by a first warm-up run that is not
counted). Each run's time is the wall time from the start of :meth:`Run.run`
to its last pass end, every writer fired on the way included, per pass
(:class:`PassClock`; the end-of-run outputs, e.g. figures, are not a pass's
cost); frames, snapshots and checkpoints are off in both, so only the
recorders differ. Wall and CPU time (the process's, all threads) are both
reported, and the wall time spent inside the recorders' ``write`` (their
engine copies included) as a share of the pass: the one number that other
load on a shared machine hardly disturbs (it misses only the cost of the
loop stopping at the sampling steps). Prints the
per-run times, the medians and the median of the paired ratios (with /
without), and the same as JSON on the last line.
"""
from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path

from bladeseg.sim.triggers import AtStart, Any, EveryPasses
from bladeseg.sim.writer import Writer

OFF = ["record.bump=false", "record.mean_speed=false", "record.displacement=false",
       "record.velocity_field_passes=[]", "record.trajectory_passes=[]", "record.layer_passes=[]"]
RECORDER_NAMES = ("bump", "layer", "mean_speed", "displacement", "velocity_field", "trajectories")
COMMON = ["run.frames_every=none", "run.snapshot_every_passes=0", "run.checkpoint_every_passes=0",
          "run.checkpoint_every_minutes=0"]


def variant_overrides(which: str, passes: int) -> list:
    """``--set`` overrides of the timed variants: ``off``, ``demo`` or ``all``."""
    if which == "off":
        return COMMON + OFF
    if which == "demo":
        return list(COMMON)
    every = "[" + ",".join(str(n) for n in range(1, passes + 1)) + "]"
    return COMMON + ["record.bump=true", "record.mean_speed=true", "record.displacement=true",
                     f"record.velocity_field_passes={every}", f"record.trajectory_passes={every}",
                     f"record.layer_passes={every}"]


class PassClock(Writer):
    """Notes the wall clock at the start of :meth:`Run.run` and at every pass
    end, after every other writer (attached last), so a pass's time holds its
    stepping and all its writers' work, and none of the end-of-run outputs."""
    name = "pass_clock"

    def __init__(self):
        super().__init__(Any(AtStart(), EveryPasses(1, skip_zero=True)))
        self.wall, self.cpu = [], []

    def write(self, run, moment, record):
        self.wall.append(time.perf_counter())
        self.cpu.append(time.process_time())


def time_run(scene_name: str, overrides: list, passes: int, where: Path) -> tuple:
    """``(wall, cpu)`` seconds per pass of one run of ``passes`` passes (stepping
    and every writer that fires during the passes); cpu is the process's CPU
    time, all threads, less disturbed than wall time by other load."""
    from bladeseg.sim.run import Run
    run = Run.create(scene_name, where, passes, overrides=overrides, console=False, progress=False, frames=False,
                     overwrite=True)
    try:
        clock = run.add_writer(PassClock())
        spent = time_recorders(run)
        run.run()
        return ((clock.wall[-1] - clock.wall[0]) / passes, (clock.cpu[-1] - clock.cpu[0]) / passes,
                spent[0] / passes)
    finally:
        run.close()


def time_recorders(run) -> list:
    """Wraps the flow recorders' ``write`` to sum their wall time (the engine
    copies they make included) into the returned one-element list."""
    spent = [0.0]
    for w in run.writers:
        if w.name in RECORDER_NAMES:
            def timed(r, moment, record, write=w.write):
                t0 = time.perf_counter()
                write(r, moment, record)
                spent[0] += time.perf_counter() - t0
            w.write = timed
    return spent


def measure(pairs: int, passes: int, with_: str, scene_name: str = "demo", log=print) -> dict:
    runs = {"off": [], with_: []}
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        time_run(scene_name, variant_overrides(with_, 1), 1, tmp / "warmup")  # compile, settle (cached)
        for i in range(pairs):
            order = ("off", with_) if i % 2 == 0 else (with_, "off")
            for which in order:
                wall, cpu, own = time_run(scene_name, variant_overrides(which, passes), passes, tmp / f"{which}{i}")
                runs[which].append((wall, cpu, own))
                log(f"pair {i + 1}: {which:4s} {wall:.3f} s/pass wall, {cpu:.3f} s/pass cpu, "
                    f"recorders' own {own:.4f} s/pass")
    result = {"scene": scene_name, "passes_per_run": passes, "pairs": pairs, "with": with_}
    for k, clock in ((0, "wall"), (1, "cpu")):
        off, on = [r[k] for r in runs["off"]], [r[k] for r in runs[with_]]
        ratios = [a / b for a, b in zip(on, off)]
        result[clock] = {"off_s_per_pass": off, "with_s_per_pass": on, "median_off": statistics.median(off),
                         "median_with": statistics.median(on), "ratios": ratios,
                         "median_ratio": statistics.median(ratios)}
        log(f"{clock}: median {result[clock]['median_off']:.3f} s/pass without, {result[clock]['median_with']:.3f} "
            f"with ({with_}); median paired ratio {result[clock]['median_ratio']:.4f}")
    own = [r[2] / r[0] for r in runs[with_]]
    result["recorders_own_share"] = {"values": own, "median": statistics.median(own)}
    log(f"the recorders' own work: median {statistics.median(own) * 100:.2f} % of the pass wall time")
    return result


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m bladeseg.studies.recorder_cost", description=__doc__.split("\n\n")[0])
    ap.add_argument("--pairs", type=int, default=3, help="paired runs (default 3)")
    ap.add_argument("--passes", type=int, default=3, help="passes per run (default 3)")
    ap.add_argument("--with", dest="with_", choices=("demo", "all"), default="all",
                    help="recorders of the timed runs: the demo's [record] table, or all on every pass (default)")
    ap.add_argument("--threads", type=int, default=None, help="CPU threads")
    args = ap.parse_args(argv)
    if args.pairs < 1 or args.passes < 1:
        print("--pairs and --passes must be at least 1", file=sys.stderr)
        return 2
    if args.threads is not None:
        COMMON.append(f"numerics.threads={args.threads}")
    result = measure(args.pairs, args.passes, args.with_)
    print(json.dumps(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
