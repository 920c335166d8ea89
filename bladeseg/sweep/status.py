"""The status table of a sweep (``status.csv``): one row per run, rewritten
atomically at every change so that a kill at any moment leaves the last
complete table.

States: ``queued`` (not started, or interrupted: it continues from its
checkpoint), ``running`` (a worker has it), ``done``, ``failed`` (with the
error's last line; retried only with ``--retry-failed``). Only the process
driving the sweep writes the table; a ``running`` row found when a sweep
starts belongs to a driver that was killed, and is queued again.
"""
from __future__ import annotations

import csv
import io
import socket
import time
from pathlib import Path

from bladeseg.errors import DamagedFileError
from bladeseg.io.atomic import atomic_text

__all__ = ["StatusTable", "STATUS_FILE", "STATES", "COLUMNS"]

STATUS_FILE = "status.csv"
STATES = ("queued", "running", "done", "failed")
COLUMNS = ("id", "case", "seed", "state", "attempts", "passes_done", "wall_seconds", "started", "finished",
           "host", "error")


def now() -> str:
    return time.strftime("%Y-%m-%dT%H:%M:%S%z")


class StatusTable:
    """Rows by run id, in plan order; :meth:`save` after every change."""

    def __init__(self, out: Path, plan):
        self.path = Path(out) / STATUS_FILE
        self.rows = {r.id: {"id": r.id, "case": r.case, "seed": r.seed, "state": "queued", "attempts": 0,
                            "passes_done": 0, "wall_seconds": 0.0, "started": "", "finished": "", "host": "",
                            "error": ""} for r in plan.runs}
        self.interrupted = []
        if self.path.exists():
            self._merge(self._read())

    def _read(self) -> list:
        try:
            with open(self.path, newline="", encoding="utf-8") as f:
                rows = list(csv.DictReader(f))
        except (OSError, UnicodeDecodeError, csv.Error) as err:
            raise DamagedFileError(f"{self.path} cannot be read ({err}); remove it to rebuild the status from "
                                   f"the run directories") from None
        if rows and not set(COLUMNS) <= set(rows[0]):
            raise DamagedFileError(f"{self.path} lacks columns {sorted(set(COLUMNS) - set(rows[0]))}; remove it "
                                   f"to rebuild the status from the run directories")
        return rows

    def _merge(self, rows):
        try:
            self._merge_rows(rows)
        except (TypeError, ValueError, KeyError) as err:
            raise DamagedFileError(f"{self.path} holds a value that is not what its column takes ({err}); remove "
                                   f"it to rebuild the status from the run directories") from None

    def _merge_rows(self, rows):
        for old in rows:
            row = self.rows.get(old["id"])
            if row is None:
                continue
            state = old["state"] if old["state"] in STATES else "queued"
            if state == "running":
                self.interrupted.append(old["id"])
                state = "queued"
            row.update(state=state, attempts=int(old["attempts"] or 0), passes_done=int(old["passes_done"] or 0),
                       wall_seconds=float(old["wall_seconds"] or 0.0), started=old["started"],
                       finished=old["finished"], host=old["host"], error=old["error"])

    def save(self):
        buf = io.StringIO()
        w = csv.DictWriter(buf, fieldnames=COLUMNS, lineterminator="\n")
        w.writeheader()
        for row in self.rows.values():
            w.writerow(row)
        atomic_text(self.path, buf.getvalue())

    def mark_running(self, run_id: str, host: str = ""):
        row = self.rows[run_id]
        row.update(state="running", attempts=row["attempts"] + 1, started=now(), finished="", error="",
                   host=host or socket.gethostname())
        self.save()

    def mark_result(self, run_id: str, result: dict):
        row = self.rows[run_id]
        row.update(state=result["state"], finished=now(), error=result.get("error", ""),
                   passes_done=result.get("passes_done", row["passes_done"]),
                   wall_seconds=row["wall_seconds"] + float(result.get("wall_seconds", 0.0)))
        if result.get("host"):
            row["host"] = result["host"]
        self.save()

    def requeue(self, run_id: str):
        self.rows[run_id].update(state="queued", error="")
        self.save()

    def counts(self) -> dict:
        out = {s: 0 for s in STATES}
        for row in self.rows.values():
            out[row["state"]] += 1
        return out

    def table(self) -> str:
        """A plain-text table for the terminal."""
        head = ("id", "state", "attempts", "passes", "wall", "error")
        body = [(r["id"], r["state"], str(r["attempts"]), str(r["passes_done"]), f"{r['wall_seconds'] / 60:.1f} min",
                 (r["error"] or "")[:70]) for r in self.rows.values()]
        widths = [max(len(x) for x in col) for col in zip(head, *body)]
        return "\n".join("  ".join(c.ljust(w) for c, w in zip(row, widths)).rstrip() for row in [head, *body])
