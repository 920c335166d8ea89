"""``bladeseg bench engine``: blade-phase throughput on the study's shallow scene.

The scene is ``h5.7-r2.5`` (h = 5.7 d_L, L_x = 6 d_L, L_z = 9.5 h, about
14 800 particles with wall and blade; ``--scene small`` halves L_x and L_z,
``deep`` is the h11 beds' depth, ``wide`` eight times the width; a comma
list times each in turn),
settled once (cached) and then timed with the blade moving at dt = t_c/50.
Each configuration (precision x threads x effects) runs in its own process,
since a process holds one Taichi runtime. Throughput counts every particle
(bed, wall, blade) times steps over the timed loop, compile time excluded.
With ``--lammps`` the peer LAMMPS GRANULAR setup runs the same scene in the
same command, alternating with bladeseg, and the ratio is reported.
``--replicas 1,16,64`` also times batches: that many copies of the bed in
one batched engine (one launch per step for all); ``--tile 8`` the bed
tiled 8 x 8 in x and z (about a million particles from the paper scene,
no new settling). Both are the loads that fill a GPU.
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from bladeseg.studies.worker import run_worker, serve

WORKER_MODULE = "bladeseg.studies.bench"
"""Times one configuration in a fresh process: ``python -m bladeseg.studies.bench worker --precision f32 ...``."""

SCENES = {
    "paper": [],
    "small": ["domain.width_over_dL=3", "domain.length_over_h=4.75"],
    # the h11 beds' depth (46 047 particles, docs/performance.md)
    "deep": ["bed.depth_over_dL=11"],
    # eight times as wide (about 118 000 particles): a load that begins to fill a GPU
    "wide": ["domain.width_over_dL=48"],
}
# the bed only needs to be at rest enough that the blade meets a dense packing
SETTLE = ["preparation.start=rest", "preparation.max_settle_time=0.8", "preparation.rest_kinetic_energy=1e-3"]


def bench_scene(name: str, overrides=()):
    """The benchmark scene; ``overrides`` ("key=value", as ``bladeseg run --set``)
    resize it, e.g. ``domain.width_over_dL=12`` for twice the particles."""
    from bladeseg import config as S
    return S.preset("h5.7-r2.5").with_overrides(SCENES[name] + SETTLE + ["name=bench-" + name] + list(overrides))


SCENE_EFFECTS = ("gravity", "friction", "rotation")
"""Effects ``--effects-off`` can switch off (the scene's ``effects.*`` switches)."""


def effects_off_overrides(names: str) -> list:
    """``"friction,rotation"`` -> scene overrides switching those effects off."""
    off = [n.strip() for n in names.split(",") if n.strip()]
    unknown = [n for n in off if n not in SCENE_EFFECTS]
    if unknown:
        raise ValueError(f"--effects-off: unknown effect {unknown[0]!r}; choose from {', '.join(SCENE_EFFECTS)}")
    return [f"effects.{n}=false" for n in off]


def measure(scene_name: str = "paper", steps: int = 2000, arch: str = "cpu", precision: str = "f64",
            threads=None, effects_off: str = "", settle_only: bool = False, overrides=(),
            profile: bool = False, replicas: int = 1, tile: int = 1,
            steps_per_launch: int | None = None) -> dict:
    """One configuration in this process (its runtime is started here): the
    settled bed (f64, cached), then ``steps`` timed blade-phase steps after 20
    for compilation and warm-up. With ``effects_off`` the same settled bed runs
    with those effects compiled out; with ``settle_only`` only the bed is
    prepared. With ``profile`` the steps run under Taichi's kernel profiler
    instead (:mod:`bladeseg.studies.kernel_time`): the record holds where the
    time went, and its throughput is the profiled one (slower). ``replicas``
    copies of the settled bed run as one batched engine; ``tile`` > 1 tiles
    it tile x tile times in the periodic x and z (a bed that many times
    larger, a blade in each tile along z, no new settling).
    ``steps_per_launch``: the engine's (1: a launch per step; default the
    engine's own, bladeseg.engine.team)."""
    from bladeseg import runtime
    runtime.init(arch=arch, precision=precision, threads=threads, kernel_profiler=profile)
    from bladeseg.engine.rebuild import replicas_to_rebuild
    from bladeseg.sim import settle as prepare
    sc = bench_scene(scene_name, overrides)
    settle_scene = sc.with_overrides(["numerics.precision=f64"])
    engine, report = prepare.settled_engine(settle_scene, log=None)
    if settle_only:
        return {"settled": report.time, "steps": report.steps}
    if effects_off:
        # the same settled bed, with the named effects compiled out; the engine
        # comes from the scene like every other one (gravity from effects.gravity)
        p = engine.particles()
        engine.close()
        engine = prepare.make_engine(sc.with_overrides(effects_off_overrides(effects_off)), particles=p,
                                     blade_moving=True)
    if replicas > 1 or tile > 1:
        engine = expanded_engine(sc.with_overrides(effects_off_overrides(effects_off)), engine, replicas, tile)
    if steps_per_launch is not None and engine.team is not None:
        engine.steps_per_launch = int(steps_per_launch)
    engine.step(20)  # compile and warm up
    # and the rebuild's kernels: a settled bed from the cache comes with its rows,
    # so their first use (a third of a second of loading compiled kernels) would
    # otherwise fall in the timed loop; with replicas, through the search for the
    # replicas that need one, as a step asks for it
    engine.rebuild(replicas_to_rebuild(engine))
    if engine.steps_per_launch > 1:
        # and the one-step kernel, which a launch that meets a shared CPU falls back on
        many, engine.steps_per_launch = engine.steps_per_launch, 1
        engine.step(2)
        engine.steps_per_launch = many
    rebuilds0, cut0 = engine.stats.rebuilds, engine.stats.shared_cpu_launches
    extra = {}
    rebuild_s = _time_rebuilds(engine)
    t0 = time.perf_counter()
    if profile:
        from bladeseg.studies.kernel_time import profile_engine
        extra["profile"] = profile_engine(engine, steps)
    else:
        engine.step(steps)
    loop = time.perf_counter() - t0
    return dict(**extra, engine="bladeseg", scene=scene_name, arch=arch, precision=precision,
                threads=threads, effects=str(engine.effects), atoms=engine.n, steps=steps,
                replicas=replicas, tile=tile, steps_per_launch=engine.steps_per_launch,
                loop_s=loop, steps_per_s=steps / loop, atom_steps_per_s=engine.n * steps / loop,
                rebuilds=engine.stats.rebuilds - rebuilds0, neighbor_capacity=engine.rows.capacity,
                # the host's wall time in the rebuilds (kernels and Python), part of loop_s
                rebuild_s=rebuild_s[0],
                # launches of many steps ended by a long wait (bladeseg.engine.team)
                shared_cpu_launches=engine.stats.shared_cpu_launches - cut0,
                contacts=engine.contact_count())


def _time_rebuilds(engine) -> list:
    """Wall time of the engine's rebuilds from now on, in the returned
    one-element list (the engine's status handling calls ``engine.rebuild``)."""
    spent = [0.0]
    rebuild = engine.rebuild

    def timed(replicas=None):
        t0 = time.perf_counter()
        try:
            rebuild(replicas)
        finally:
            spent[0] += time.perf_counter() - t0

    engine.rebuild = timed
    return spent


def expanded_engine(scene, engine, replicas: int, tile: int):
    """The settled bed of ``engine`` (closed here) as ``replicas`` identical
    copies in one batched engine, or tiled ``tile`` x ``tile`` times in x and
    z. Identical copies do the same work per step as different seeds; their
    rebuilds fall on the same steps. They start from the settled positions
    and velocities with no tangential history (a state is one engine's)."""
    from bladeseg.build.engine_inputs import engine_inputs
    from bladeseg.engine import Engine
    from bladeseg.particles import ParticleArrays
    p, box = engine.particles(), engine.box
    engine.close()
    if tile > 1:
        p, box = tiled(p, box, tile)
    inputs = engine_inputs(scene)
    sizes = [len(p)] * replicas if replicas > 1 else None
    return Engine(ParticleArrays.concatenate([p] * replicas), box, inputs.contact, replicas=sizes,
                  **inputs.engine_kwargs(True))


def tiled(p, box, tile: int):
    """Particles ``p`` in the periodic ``box`` repeated ``tile`` x ``tile`` times in
    x and z, and the box that holds them: the same periodic bed, larger."""
    from bladeseg.particles import ParticleArrays
    from bladeseg.space import Box
    shifts = [(ix * box.lx, 0.0, iz * box.lz) for iz in range(tile) for ix in range(tile)]
    copies = [ParticleArrays(p.position + np.array(d), p.radius, p.kind, p.velocity, p.angular_velocity)
              for d in shifts]
    return ParticleArrays.concatenate(copies), Box(box.lx * tile, box.ly, box.lz * tile)


def find_lammps_bench() -> Path | None:
    """The peer setup ``shared/peers/lammps/bench`` beside or above the checkout."""
    here = Path(__file__).resolve().parent
    for base in [Path.cwd(), *Path.cwd().parents, here, *here.parents]:
        for cand in (base / "shared" / "peers" / "lammps" / "bench",
                     base.parent / "shared" / "peers" / "lammps" / "bench"):
            if cand.exists():
                return cand
    return None


def _worker_args(scene_name, steps, arch, overrides, **extra) -> list:
    args = ["--scene", scene_name, "--steps", str(steps), "--arch", arch]
    for kv in overrides or ():
        args += ["--set", kv]
    for flag, value in extra.items():
        if value is True:
            args.append("--" + flag.replace("_", "-"))
        elif value not in (None, False, ""):
            args += ["--" + flag.replace("_", "-"), str(value)]
    return args


def run_lammps(script: Path, scene_name: str, config: str, steps: int) -> list:
    """The LAMMPS peer's records for one of its configurations (its own script, its own process)."""
    out = subprocess.run([sys.executable, str(script), "--scene", scene_name, "--configs", config,
                          "--steps", str(steps), "--json"], capture_output=True, text=True)
    if out.returncode != 0:
        raise RuntimeError(f"LAMMPS bench failed:\n{out.stderr[-3000:]}")
    return json.loads(out.stdout[out.stdout.index("["):])


def bench_engine(scene_name="paper", steps=2000, arch="cpu", precisions=("f64", "f32"), threads=("1", "2"),
                 effects_off="friction,rotation", lammps: Path | None = None, lammps_configs=("serial", "mpi2"),
                 overrides=(), repeats=3, as_json=False, profile=False, replicas=(1,), tiles=(1,),
                 processes=(1,), steps_per_launch=(None,)) -> list:
    """Time every configuration (precision x threads, plus ``effects_off`` at
    the first precision and the last thread count) ``repeats`` times, each in
    its own process, alternating with the LAMMPS peer's configurations when
    ``lammps`` (its bench script) is given. Prints a line per run (unless
    ``as_json``) and then the summary table; returns the runs, the summary
    (:func:`summarize`) and the profiles (the command prints them as JSON). Each replica
    count and each tiling is a configuration of its own (a tiled bed runs
    as one replica). ``processes`` P > 1 runs P copies of a one-bed
    configuration at once, each in its own process: the sweep's other way
    of using several cores (their particle-steps over the slowest one's loop).
    ``steps_per_launch`` lists the engine's steps per launch to time for each
    precision x threads (None: its default; 1: a launch per step)."""
    if overrides and lammps:
        raise ValueError("--set changes the scene; the LAMMPS peer runs only its own scenes: drop --lammps")
    print("preparing the settled bed (cached after the first time)...", file=sys.stderr, flush=True)
    run_worker(WORKER_MODULE, _worker_args(scene_name, steps, arch, overrides, precision="f64", settle_only=True))
    sizes = [(int(r), 1) for r in replicas] + [(1, int(k)) for k in tiles if int(k) > 1]
    launches = list(steps_per_launch)
    configs = [(p, t, "", r, k, 1, spl) for p in precisions for t in threads for r, k in sizes
               for spl in (launches if (r, k) == (1, 1) else launches[:1])]
    # processes side by side with each steps-per-launch setting: spinning
    # members are what a CPU shared with another process punishes
    configs += [(p, t, "", 1, 1, int(n), spl) for p in precisions for t in threads
                for n in processes if int(n) > 1 for spl in launches]
    if effects_off:
        configs.append((precisions[0], threads[-1], effects_off, 1, 1, 1, launches[0]))
    lammps_cfgs = list(lammps_configs) if lammps else []
    rows = []
    # alternate engines so that drifts of a shared machine hit both alike
    for rnd in range(repeats):
        for k in range(max(len(configs), len(lammps_cfgs))):
            records = []
            if k < len(configs):
                prec, thr, off, rep, tile, procs, spl = configs[k]
                args = _worker_args(scene_name, steps, arch, overrides, precision=prec, threads=thr,
                                    effects_off=off, replicas=rep, tile=tile, steps_per_launch=spl)
                records.append(run_concurrently(args, procs))
            if k < len(lammps_cfgs):
                records += run_lammps(lammps, scene_name, lammps_cfgs[k], steps)
            for rec in records:
                rec["round"] = rnd
                rows.append(rec)
                if not as_json:
                    print(_line(rec), flush=True)
    summary = summarize(rows)
    profiles = []
    if profile:  # once per configuration, after the timed rounds (the profiler slows what it measures)
        from bladeseg.studies.kernel_time import profile_table
        for prec, thr, off, rep, tile, procs, spl in configs:
            if not off and rep == 1 and tile == 1 and procs == 1 and spl == launches[0]:
                args = _worker_args(scene_name, steps, arch, overrides, precision=prec, threads=thr, profile=True)
                profiles.append(run_worker(WORKER_MODULE, args))
    if not as_json:
        print(table(summary))
        for rec in profiles:
            print("\n" + profile_table(rec))
    return {"scene": scene_name, "runs": rows, "summary": summary, "profiles": profiles}


def run_concurrently(args, processes: int) -> dict:
    """One configuration's record, or with ``processes`` > 1 that many of its
    workers started together: particles summed, loop time the slowest's."""
    if processes == 1:
        return run_worker(WORKER_MODULE, args)
    from concurrent.futures import ThreadPoolExecutor
    with ThreadPoolExecutor(processes) as pool:
        recs = list(pool.map(lambda _: run_worker(WORKER_MODULE, args), range(processes)))
    out = dict(recs[0])
    loop = max(r["loop_s"] for r in recs)
    atoms = sum(r["atoms"] for r in recs)
    out.update(processes=processes, atoms=atoms, loop_s=loop, atom_steps_per_s=atoms * out["steps"] / loop,
               steps_per_s=out["steps"] / loop, rebuilds=sum(r["rebuilds"] for r in recs))
    return out


def _config_key(r):
    if r["engine"] == "bladeseg":
        return ("bladeseg", r["arch"], r["precision"], r["threads"], r["effects"], r.get("replicas", 1),
                r.get("tile", 1), r.get("processes", 1), r.get("steps_per_launch", 1))
    return ("LAMMPS", r["pair"], r["config"])


def summarize(rows):
    """Median throughput per configuration over the rounds, with min and max,
    and the ratio of medians to the best LAMMPS configuration."""
    groups = {}
    for r in rows:
        groups.setdefault(_config_key(r), []).append(r)
    out = []
    for key, rs in groups.items():
        vals = sorted(x["atom_steps_per_s"] for x in rs)
        rec = dict(rs[0])
        rec.pop("round", None)
        rec.update(atom_steps_per_s=float(np.median(vals)), min_atom_steps_per_s=vals[0],
                   max_atom_steps_per_s=vals[-1], rounds=len(vals))
        out.append(rec)
    best = max((r["atom_steps_per_s"] for r in out if r["engine"] != "bladeseg"), default=None)
    for r in out:
        if best:
            r["ratio_to_best_lammps"] = r["atom_steps_per_s"] / best
    return out


def _line(r):
    if r["engine"] == "bladeseg":
        what = f"bladeseg {r['arch']} {r['precision']} threads={r['threads']} [{r['effects']}]"
        if r.get("scene"):
            what += f" scene={r['scene']}"
        for key, label in (("replicas", "replicas"), ("tile", "tile"), ("processes", "processes"),
                           ("steps_per_launch", "steps/launch")):
            if r.get(key, 1) > 1:
                what += f" {label}={r[key]}"
    else:
        what = f"{r['engine']} {r['pair']} {r['config']}"
    rebuilt = ""
    if r.get("rebuild_s") is not None:
        rebuilt = f" ({r['rebuilds']} rebuilds: {r['rebuild_s']:.2f} s)"
    return (f"{what}: {r['atoms']} particles, {r['steps']} steps, {r['loop_s']:.2f} s{rebuilt}, "
            f"{r['atom_steps_per_s'] / 1e6:.2f} M particle-steps/s")


def table(rows):
    lines = ["| engine | configuration | particles | particle-steps/s (median) | range | ratio to best LAMMPS |",
             "|---|---|---|---|---|---|"]
    for r in rows:
        if r["engine"] == "bladeseg":
            cfg = f"{r['arch']}, {r['precision']}" + (f", {r['threads']} thread(s)" if r["arch"] == "cpu" else "")
            if "friction=off" in r["effects"]:
                cfg += ", friction+rotation off"
            if r.get("replicas", 1) > 1:
                cfg += f", {r['replicas']} replicas"
            if r.get("tile", 1) > 1:
                cfg += f", tiled {r['tile']}x{r['tile']}"
            if r.get("processes", 1) > 1:
                cfg += f", {r['processes']} processes at once"
            if r.get("steps_per_launch", 1) > 1:
                cfg += f", {r['steps_per_launch']} steps/launch"
            name = "bladeseg"
        else:
            cfg, name = f"pair {r['pair']}, {r['config']}", "LAMMPS"
        ratio = f"{r['ratio_to_best_lammps']:.2f}" if "ratio_to_best_lammps" in r else "-"
        spread = f"{r['min_atom_steps_per_s'] / 1e6:.2f}-{r['max_atom_steps_per_s'] / 1e6:.2f} M"
        lines.append(f"| {name} | {cfg} | {r['atoms']} | {r['atom_steps_per_s'] / 1e6:.2f} M | {spread} | {ratio} |")
    return "\n".join(lines)


def _worker(argv) -> dict:
    ap = argparse.ArgumentParser(prog=f"python -m {WORKER_MODULE} worker")
    ap.add_argument("--scene", default="paper")
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--arch", default="cpu")
    ap.add_argument("--precision", default="f64")
    ap.add_argument("--threads", type=int, default=None)
    ap.add_argument("--effects-off", default="")
    ap.add_argument("--settle-only", action="store_true")
    ap.add_argument("--set", action="append")
    ap.add_argument("--profile", action="store_true")
    ap.add_argument("--replicas", type=int, default=1)
    ap.add_argument("--tile", type=int, default=1)
    ap.add_argument("--steps-per-launch", type=int, default=None)
    a = ap.parse_args(argv)
    return measure(a.scene, a.steps, a.arch, a.precision, a.threads, a.effects_off, a.settle_only, a.set or (),
                   a.profile, a.replicas, a.tile, a.steps_per_launch)


if __name__ == "__main__":
    sys.exit(serve(sys.argv[1:], _worker, "bladeseg bench engine"))
