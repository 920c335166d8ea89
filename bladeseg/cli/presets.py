"""``bladeseg presets``: the preset scenes with their size and estimated cost."""
from __future__ import annotations

__all__ = ["register", "run", "MEASURED_RATES", "estimated_rate", "duration"]

MEASURED_RATES = ((3881, 3.4e6), (14790, 1.05e7), (46047, 5.6e6))
"""Throughput [particle-steps/s] on 2 CPU cores in f64: the ``demo`` preset
(3881 particles, 30 passes) and one full pass of ``h5.7-r2.5`` (14 790
particles), measured; for the ``h11`` beds (46 047 particles) that pass's
rate times 0.53, the ratio of ``bladeseg bench engine`` throughputs of the
h = 11 d_L bed and the shallow one timed alternately (docs/performance.md).
``bladeseg presets`` interpolates in the particle count between them and
holds the last value beyond (the ``h16.3`` beds were not measured)."""


def estimated_rate(n_particles: int) -> float:
    for (n0, r0), (n1, r1) in zip(MEASURED_RATES, MEASURED_RATES[1:]):
        if n_particles <= n1:
            w = max(0.0, (n_particles - n0) / (n1 - n0))
            return r0 + w * (r1 - r0)
    return MEASURED_RATES[-1][1]


def duration(seconds: float) -> str:
    """A duration in the largest unit that keeps it readable."""
    if seconds < 90:
        return f"{seconds:.0f} s"
    if seconds < 5400:
        return f"{seconds / 60:.0f} min"
    if seconds < 2 * 86400:
        return f"{seconds / 3600:.1f} h"
    return f"{seconds / 86400:.1f} d"


def register(subparsers):
    p = subparsers.add_parser("presets", help="list the preset scenes with their cost")
    p.add_argument("--rate", type=float, default=None,
                   help="throughput for the estimates, particle-steps/s (default: measured rates)")
    p.add_argument("--describe", action="store_true", help="also print each preset's description")
    p.set_defaults(handler=run)


def run(args) -> int:
    from bladeseg import config
    rows = []
    for name in config.list_presets():
        scene = config.preset(name)
        c = config.estimate_counts(scene)
        steps = scene.steps_per_pass
        cost = c.total * steps
        rate = args.rate or estimated_rate(c.total)
        rows.append((name, c.large, c.small, c.wall, c.blade, c.total, steps, cost, cost / rate,
                     scene.run.passes, config.preset_description(name)))
    header = ("preset", "large", "small", "wall", "blade", "total", "steps/pass", "p-steps/pass",
              "wall/pass", "passes")
    table = [header] + [(r[0], *(f"{v:d}" for v in r[1:7]), f"{r[7]:.3g}", duration(r[8]), str(r[9]))
                        for r in rows]
    widths = [max(len(row[i]) for row in table) for i in range(len(header))]
    for k, row in enumerate(table):
        print("  ".join(cell.ljust(w) if i == 0 else cell.rjust(w) for i, (cell, w) in enumerate(zip(row, widths))))
        if k == 0:
            print("  ".join("-" * w for w in widths))
    how = (f"{args.rate:.3g} particle-steps/s (--rate)" if args.rate else
           "throughputs on 2 CPU cores in f64 (3.4e6 particle-steps/s for demo, 1.05e7 for one pass "
           "of h5.7-r2.5, 5.6e6 for the h11 beds from their benchmark ratio to it; --rate to override)")
    print(f"\nwall/pass estimated at {how}; a GPU runs large beds faster. Settling is extra (cached).")
    if args.describe:
        print()
        for r in rows:
            print(f"{r[0]}: {r[10]}")
    return 0
