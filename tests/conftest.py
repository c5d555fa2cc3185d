import os
from pathlib import Path

import torch

torch.set_num_threads(1)
# SMAX's tests compile the same JAX steps in several test files and xdist workers: compile each once per checkout
os.environ.setdefault("JAX_COMPILATION_CACHE_DIR", str(Path(__file__).resolve().parents[1] / ".pytest_cache" / "jax"))
os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "0.1")
