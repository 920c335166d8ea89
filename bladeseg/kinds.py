"""Particle kind codes, shared by kernels, snapshots and renderers.

Codes are stable (they are written into snapshot files): 0 small, 1 large,
2 wall, 3 blade. Kinds >= WALL are kinematic: their motion is prescribed and
they feel no force.
"""
SMALL = 0
LARGE = 1
WALL = 2
BLADE = 3
NAMES = ("small", "large", "wall", "blade")
CODES = {name: code for code, name in enumerate(NAMES)}
N_KINDS = 4
FIRST_KINEMATIC = WALL


def code(name_or_code) -> int:
    if isinstance(name_or_code, str):
        try:
            return CODES[name_or_code]
        except KeyError:
            raise ValueError(f"unknown particle kind {name_or_code!r}; one of {NAMES}") from None
    c = int(name_or_code)
    if not 0 <= c < N_KINDS:
        raise ValueError(f"kind code {c} out of range 0..{N_KINDS - 1}")
    return c


def is_kinematic(c: int) -> bool:
    return c >= FIRST_KINEMATIC
