"""``bladeseg bench engine``: blade-phase throughput on the study's shallow scene.

The scene is ``h5.7-r2.5`` (h = 5.7 d_L, L_x = 6 d_L, L_z = 9.5 h, about
14 800 particles with wall and blade; ``--scene small`` halves L_x and L_z),
settled once (cached) and then timed with the blade moving at dt = t_c/50.
Each configuration (precision x threads x effects) runs in its own process,
since a process holds one Taichi runtime. Throughput counts every particle
(bed, wall, blade) times steps over the timed loop, compile time excluded.
With ``--lammps`` the peer LAMMPS GRANULAR setup runs the same scene in the
same command, alternating with bladeseg, and the ratio is reported.
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

SCENES = {
    "paper": [],
    "small": ["domain.width_over_dL=3", "domain.length_over_h=4.75"],
}
# the bed only needs to be at rest enough that the blade meets a dense packing
SETTLE = ["preparation.start=rest", "preparation.max_settle_time=0.8", "preparation.rest_kinetic_energy=1e-3"]


def bench_scene(name: str, overrides=()):
    """The benchmark scene; ``overrides`` ("key=value", as ``bladeseg run --set``)
    resize it, e.g. ``domain.width_over_dL=12`` for twice the particles."""
    from bladeseg import config as S
    return S.preset("h5.7-r2.5").with_overrides(SCENES[name] + SETTLE + ["name=bench-" + name] + list(overrides))


def worker(a):
    from bladeseg import runtime
    runtime.init(arch=a.arch, precision=a.precision, threads=a.threads)
    from bladeseg.sim import settle as prepare
    sc = bench_scene(a.scene, a.set or ())
    settle_scene = sc.with_overrides(["numerics.precision=f64"])
    engine, report = prepare.settled_engine(settle_scene, log=None)
    if a.settle_only:
        print(json.dumps({"settled": report.time, "steps": report.steps}))
        return
    if a.effects_off:
        # the same settled bed, with the named effects compiled out
        from bladeseg.effects import Effects
        off = set(a.effects_off.split(","))
        eff = Effects(**{k: (k not in off) for k in Effects.names()})
        p = engine.particles()
        engine.close()
        from bladeseg.engine import Engine
        from bladeseg import config as S
        engine = Engine(p, S.build_box(sc), prepare.contact_model(sc), dt=sc.dt, effects=eff,
                        density=sc.bed.density, blade_velocity=(0, 0, sc.blade.speed),
                        gravity=(0, -9.8, 0), skin=sc.numerics.skin, kinematic_speed=sc.blade.speed)
    engine.step(20)  # compile and warm up
    rebuilds0 = engine.stats.rebuilds
    t0 = time.perf_counter()
    engine.step(a.steps)
    loop = time.perf_counter() - t0
    rec = dict(engine="bladeseg", scene=a.scene, arch=a.arch, precision=a.precision,
               threads=a.threads, effects=str(engine.effects), atoms=engine.n, steps=a.steps,
               loop_s=loop, steps_per_s=a.steps / loop, atom_steps_per_s=engine.n * a.steps / loop,
               rebuilds=engine.stats.rebuilds - rebuilds0, neighbor_capacity=engine.rows.capacity,
               contacts=engine.contact_count())
    print(json.dumps(rec))


def find_lammps_bench() -> Path | None:
    """The peer setup ``shared/peers/lammps/bench`` beside or above the checkout."""
    here = Path(__file__).resolve().parent
    for base in [Path.cwd(), *Path.cwd().parents, here, *here.parents]:
        for cand in (base / "shared" / "peers" / "lammps" / "bench",
                     base.parent / "shared" / "peers" / "lammps" / "bench"):
            if cand.exists():
                return cand
    return None


def _run_worker(args_list):
    cmd = [sys.executable, "-m", "bladeseg.studies.bench", "worker"] + args_list
    out = subprocess.run(cmd, capture_output=True, text=True)
    if out.returncode != 0:
        raise RuntimeError(f"bench worker failed ({' '.join(args_list)}):\n{out.stderr[-3000:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def main(argv=None):
    ap = argparse.ArgumentParser(prog="bladeseg bench engine", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scene", choices=sorted(SCENES), default="paper")
    ap.add_argument("--steps", type=int, default=2000, help="timed blade-phase steps per configuration")
    ap.add_argument("--arch", default="cpu")
    ap.add_argument("--precision", default="f64,f32", help="comma list of f64, f32")
    ap.add_argument("--threads", default="1,2", help="comma list of CPU thread counts")
    ap.add_argument("--effects-off", default="friction,rotation",
                    help="also time this comma list of effects switched off ('' to skip)")
    ap.add_argument("--lammps", nargs="?", const="auto", default=None,
                    help="also run the LAMMPS peer (path to its bench script, or auto-detect)")
    ap.add_argument("--lammps-configs", default="serial,mpi2")
    ap.add_argument("--set", action="append", metavar="KEY=VALUE",
                    help="override a scene key, e.g. domain.width_over_dL=12 (repeatable)")
    ap.add_argument("--repeats", type=int, default=3,
                    help="alternating rounds; the table reports each configuration's median (shared "
                         "machines scatter single runs by 10-30 %%)")
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args(argv)

    common = ["--scene", a.scene, "--steps", str(a.steps), "--arch", a.arch]
    for kv in a.set or ():
        common += ["--set", kv]
    if a.set and a.lammps:
        raise SystemExit("--set changes the scene; the LAMMPS peer runs only its own scenes: drop --lammps")
    print("preparing the settled bed (cached after the first time)...", file=sys.stderr, flush=True)
    _run_worker(common + ["--precision", "f64", "--settle-only"])
    configs = [(p, t, "") for p in a.precision.split(",") for t in a.threads.split(",")]
    if a.effects_off:
        configs.append((a.precision.split(",")[0], a.threads.split(",")[-1], a.effects_off))
    lammps = None
    if a.lammps:
        lammps = Path(a.lammps) if a.lammps != "auto" else find_lammps_bench()
        if lammps is None or not lammps.exists():
            raise SystemExit("LAMMPS peer bench not found; pass its path: --lammps PATH/peers/lammps/bench")
    lammps_cfgs = a.lammps_configs.split(",") if lammps else []
    rows = []
    # alternate engines so that drifts of a shared machine hit both alike
    for rnd in range(a.repeats):
        for k in range(max(len(configs), len(lammps_cfgs))):
            if k < len(configs):
                prec, thr, off = configs[k]
                extra = ["--precision", prec, "--threads", thr] + (["--effects-off", off] if off else [])
                rec = _run_worker(common + extra)
                rec["round"] = rnd
                rows.append(rec)
                if not a.json:
                    print(_line(rec), flush=True)
            if k < len(lammps_cfgs):
                out = subprocess.run([sys.executable, str(lammps), "--scene", a.scene, "--configs", lammps_cfgs[k],
                                      "--steps", str(a.steps), "--json"], capture_output=True, text=True)
                if out.returncode != 0:
                    raise RuntimeError(f"LAMMPS bench failed:\n{out.stderr[-3000:]}")
                for rec in json.loads(out.stdout[out.stdout.index("["):]):
                    rec["round"] = rnd
                    rows.append(rec)
                    if not a.json:
                        print(_line(rec), flush=True)
    summary = summarize(rows)
    if a.json:
        print(json.dumps({"runs": rows, "summary": summary}, indent=1))
    else:
        print(table(summary))
    return summary


def _config_key(r):
    if r["engine"] == "bladeseg":
        return ("bladeseg", r["arch"], r["precision"], r["threads"], r["effects"])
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
    else:
        what = f"{r['engine']} {r['pair']} {r['config']}"
    return (f"{what}: {r['atoms']} particles, {r['steps']} steps, {r['loop_s']:.2f} s, "
            f"{r['atom_steps_per_s'] / 1e6:.2f} M particle-steps/s")


def table(rows):
    lines = ["| engine | configuration | particle-steps/s (median) | range | ratio to best LAMMPS |",
             "|---|---|---|---|---|"]
    for r in rows:
        if r["engine"] == "bladeseg":
            cfg = f"{r['arch']}, {r['precision']}, {r['threads']} thread(s)"
            if "friction=off" in r["effects"]:
                cfg += ", friction+rotation off"
            name = "bladeseg"
        else:
            cfg, name = f"pair {r['pair']}, {r['config']}", "LAMMPS"
        ratio = f"{r['ratio_to_best_lammps']:.2f}" if "ratio_to_best_lammps" in r else "-"
        spread = f"{r['min_atom_steps_per_s'] / 1e6:.2f}-{r['max_atom_steps_per_s'] / 1e6:.2f} M"
        lines.append(f"| {name} | {cfg} | {r['atom_steps_per_s'] / 1e6:.2f} M | {spread} | {ratio} |")
    return "\n".join(lines)


def _worker_main(argv):
    ap = argparse.ArgumentParser()
    ap.add_argument("--scene", default="paper")
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--arch", default="cpu")
    ap.add_argument("--precision", default="f64")
    ap.add_argument("--threads", type=int, default=None)
    ap.add_argument("--effects-off", default="")
    ap.add_argument("--settle-only", action="store_true")
    ap.add_argument("--set", action="append")
    worker(ap.parse_args(argv))


if __name__ == "__main__":
    if len(sys.argv) > 1 and sys.argv[1] == "worker":
        _worker_main(sys.argv[2:])
    else:
        main(sys.argv[1:])
