"""An agent's own draws from torch's and NumPy's global generators, apart from every other agent's."""

import contextlib
from collections.abc import Iterator

import numpy as np
import torch as th


class RandomStream:
    """
    A saved state of torch's CPU generator and NumPy's global one, swapped in around the calls of one agent.

    Agents of a team that share a process would otherwise share one stream: agent ``k``'s samples would depend on
    how many draws the agents before it made. With its own stream, an agent draws the same numbers whether it runs
    beside others (the loop engine) or alone in its own process (the Ray engine). The stream starts from the global
    state at its creation, i.e. right after the agent is seeded and built.
    """

    def __init__(self) -> None:
        self._torch = th.get_rng_state()
        self._numpy = np.random.get_state()

    @contextlib.contextmanager
    def active(self) -> Iterator[None]:
        """Run the block on this stream; the global generators are restored afterwards."""
        torch_state, numpy_state = th.get_rng_state(), np.random.get_state()
        th.set_rng_state(self._torch)
        np.random.set_state(self._numpy)
        try:
            yield
        finally:
            self._torch, self._numpy = th.get_rng_state(), np.random.get_state()
            th.set_rng_state(torch_state)
            np.random.set_state(numpy_state)
