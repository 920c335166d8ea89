"""A reader of LAMMPS text dumps for the tests, written from the format's
description (the ``dump`` command's documentation), independent of
:mod:`bladeseg.io`: a file is ``ITEM:`` sections, one block of them per frame."""
import numpy as np


def parse_lammps_dump(text: str) -> list:
    """Every frame of a LAMMPS text dump: ``ITEM: <name>`` lines start the
    sections; ``BOX BOUNDS`` is followed by its boundary flags and three
    ``lo hi`` lines, ``ATOMS`` by its column names and one line per atom."""
    lines = text.splitlines()
    frames, i, frame = [], 0, None
    while i < len(lines):
        line = lines[i]
        assert line.startswith("ITEM: "), (i, line)
        item = line[6:]
        if item == "TIMESTEP":
            frame = {}
            frames.append(frame)
            frame["timestep"] = int(lines[i + 1]); i += 2
        elif item == "TIME":
            time = float(lines[i + 1]); i += 2
            # LAMMPS writes TIME before TIMESTEP: it belongs to the frame that follows
            assert lines[i] == "ITEM: TIMESTEP"
            frame = {"time": time}
            frames.append(frame)
            frame["timestep"] = int(lines[i + 1]); i += 2
        elif item == "NUMBER OF ATOMS":
            frame["n"] = int(lines[i + 1]); i += 2
        elif item.startswith("BOX BOUNDS"):
            frame["boundary"] = item.split()[2:]
            frame["box"] = np.array([[float(v) for v in lines[i + k].split()] for k in (1, 2, 3)])
            i += 4
        elif item.startswith("ATOMS"):
            cols = item.split()[1:]
            rows = [lines[i + 1 + k].split() for k in range(frame["n"])]
            assert all(len(r) == len(cols) for r in rows)
            for k, c in enumerate(cols):
                frame[c] = np.array([r[k] for r in rows], dtype=float)
            frame["columns"] = cols
            i += 1 + frame["n"]
        else:
            raise AssertionError(f"unknown item {item!r}")
    return frames
