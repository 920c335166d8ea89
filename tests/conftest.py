"""One Taichi runtime for the whole test session (cpu, f64, 2 threads).
Tests that need another precision run it in a subprocess."""
from bladeseg import runtime

runtime.init(arch="cpu", precision="f64", threads=2)
