"""The GPU code path, run on Taichi's Vulkan backend (on a machine without a
GPU, Mesa's software Vulkan, lavapipe, which the README's set-up installs):
the analytic validation cases pass on it, it is bitwise repeatable, and over a
thousand steps of a colliding gas it follows the CPU's trajectory to round-off (later, in a
pile, a round-off difference flips a stick-slip decision and grows as in any
chaotic system: the backends do not share
bits, since their compilers order floating-point operations differently).

Everything runs in one subprocess on ``--arch vulkan`` (a process holds one
Taichi runtime), in the session's precision."""
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from bladeseg.runtime import available_arches
from bladeseg.studies.validate_conservation import gas

ROOT = Path(__file__).resolve().parents[2]
STEPS = 1000
# 1000 steps of the validation's gas of 125 spinning, colliding spheres: about 30 rebuilds and
# binary frictional collisions. Measured (lavapipe, Mesa 22.3): the backends differ by
# 8e-13 of a radius in f64 and 1.2e-6 in f32 by then, growing steadily; in a settling
# pile instead a one-ulp difference flips a stick-slip decision within tens of steps
# the cases closest to the GPU path's own code: many pairs in one large grid
# (the phase scan: 95 697 cells, the case a skipped serial loop broke),
# momentum with rebuilds, and ownership changes across the periodic boundary
# (the gas below has torques); ``bladeseg validate --arch vulkan`` runs all
CASES = ("impact-phases", "momentum", "periodic-history")

SCRIPT = """
import json, sys
import numpy as np
from bladeseg import runtime
runtime.init(arch="vulkan", precision=sys.argv[1])
sys.path.insert(0, sys.argv[2])
from bladeseg.studies import validate as V
runs = []
for _ in range(2):
    e = V.gas()
    assert e.parallel_rebuild
    e.step(int(sys.argv[3]))
    runs.append(np.concatenate([e.positions(), e.velocities(), e.angular_velocities()], 1))
    rebuilds = e.stats.rebuilds
    e.close()
np.save(sys.argv[4], runs[0])
checks = [c.to_dict() | {"passed": c.passed} for name in sys.argv[5].split(",") for c in V.CASES[name]()]
print(json.dumps({"repeatable": bool(np.array_equal(runs[0], runs[1])), "rebuilds": rebuilds,
                  "checks": checks}))
"""


def has_vulkan_driver() -> bool:
    icd = [Path(d) for d in ("/usr/share/vulkan/icd.d", "/etc/vulkan/icd.d")]
    return "vulkan" in available_arches() and any(d.is_dir() and any(d.glob("*.json")) for d in icd)


# every test of the module on one worker: its module fixture (real runs) is computed once
pytestmark = pytest.mark.xdist_group("vulkan")


@pytest.fixture(scope="module")
def on_vulkan(tmp_path_factory, precision):
    if not has_vulkan_driver():
        pytest.skip("no Vulkan driver here (apt-get install mesa-vulkan-drivers libvulkan1)")
    out = tmp_path_factory.mktemp("vulkan") / "state.npy"
    r = subprocess.run([sys.executable, "-c", SCRIPT, precision, str(ROOT), str(STEPS), str(out), ",".join(CASES)],
                       capture_output=True, text=True, timeout=900)
    assert r.returncode == 0, r.stderr[-3000:]
    result = json.loads(r.stdout.strip().splitlines()[-1])
    result["state"] = np.load(out)
    return result


@pytest.mark.slow
def test_validation_cases_pass_on_vulkan(on_vulkan):
    failed = [c for c in on_vulkan["checks"] if not c["passed"]]
    assert on_vulkan["checks"] and not failed, failed


@pytest.mark.slow
def test_vulkan_is_bitwise_repeatable(on_vulkan):
    assert on_vulkan["repeatable"]


@pytest.mark.slow
def test_vulkan_follows_the_cpu_to_round_off(on_vulkan, tolerance):
    """The same gas, 1000 steps with rebuilds and frictional collisions:
    positions agree to 1e-9 of a radius in f64 (1e-4 in f32), velocities
    and spins to as much of their initial scale (0.3 m/s, 50 rad/s)."""
    e = gas()
    e.step(STEPS)
    cpu = np.concatenate([e.positions(), e.velocities(), e.angular_velocities()], 1)
    assert e.stats.rebuilds == on_vulkan["rebuilds"] and e.stats.rebuilds > 1
    e.close()
    gpu = on_vulkan["state"]
    tol = tolerance(f64=1e-9, f32=1e-4)
    for cols, scale in ((slice(0, 3), 2e-3), (slice(3, 6), 0.3), (slice(6, 9), 50.0)):
        assert np.abs(gpu[:, cols] - cpu[:, cols]).max() < tol * scale
