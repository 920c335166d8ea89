"""Files of a run directory, one module per format: atomic writes
(:mod:`~bladeseg.io.atomic`), metrics (:mod:`~bladeseg.io.metrics`),
profiles (:mod:`~bladeseg.io.profiles`), snapshots
(:mod:`~bladeseg.io.snapshot`), checkpoints (:mod:`~bladeseg.io.checkpoint`),
strict JSON (:mod:`~bladeseg.io.jsonsafe`). No Taichi here."""
