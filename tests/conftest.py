"""One Taichi runtime for the whole test session (cpu, f64, 2 threads).
Tests that need another precision run it in a subprocess."""
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from bladeseg import runtime  # noqa: E402

runtime.init(arch="cpu", precision="f64", threads=2)
