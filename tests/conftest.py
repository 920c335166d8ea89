"""One Taichi runtime for the whole test session (cpu, f64, 2 threads).
Tests that need another precision run it in a subprocess."""
import pytest

from bladeseg import runtime

runtime.init(arch="cpu", precision="f64", threads=2)


@pytest.fixture(scope="module", autouse=True)
def bed_cache(tmp_path_factory):
    """Each test module settles into its own cache: the user's settled-bed
    cache stays untouched and modules do not see each other's beds."""
    path = tmp_path_factory.mktemp("bed-cache")
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("BLADESEG_CACHE", str(path))
        yield path
