import os
from pathlib import Path

import pytest
import torch

torch.set_num_threads(1)
# SMAX's tests compile the same JAX steps in several test files and xdist workers: compile each once per checkout
os.environ.setdefault("JAX_COMPILATION_CACHE_DIR", str(Path(__file__).resolve().parents[1] / ".pytest_cache" / "jax"))
os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "0.1")


@pytest.fixture(scope="module")
def ray_address() -> str:
    """The test cluster's address (``.ci/run`` starts a two-node one); the test skips without one, fails in CI."""
    address, reason = os.environ.get("SB3_FDMARL_TEST_RAY_ADDRESS"), None
    try:
        import ray  # noqa: F401
    except ImportError:
        reason = "Ray is not installed: pip install 'sb3_fdmarl[ray]'"
    if reason is None and address is None:
        reason = "no Ray cluster: set SB3_FDMARL_TEST_RAY_ADDRESS (.ci/run starts a two-node one with .ci/ray.sh)"
    if reason is not None:
        if os.environ.get("SB3_FDMARL_REQUIRE_RAY"):
            pytest.fail(reason)
        pytest.skip(reason)
    return address
