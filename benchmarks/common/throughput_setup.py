"""
The Traffic Junction cases every throughput benchmark times (``benchmarks.runners.throughput``,
``benchmarks.runners.cost_split``, ``benchmarks.runners.throughput_commits``): the levels, the methods, the engines
and the A2C settings they share, so that only the number of agents differs between the levels.
"""

from typing import Any

DIFFICULTIES = ("easy", "medium", "hard")
TJ_METHODS: dict[str, dict[str, Any]] = {
    "fdmarl": dict(comm_dim=8, influence_coef=0.1),
    "ia2c": dict(comm_dim=0, influence_coef=0.0),
}
ENGINES = ("stacked", "loop")
POLICY_KWARGS: dict[str, Any] = dict(net_arch=[64, 64])
TJ_AGENT_KWARGS: dict[str, Any] = dict(n_steps=8, learning_rate=7e-4, ent_coef=0.01, gamma=0.99)
