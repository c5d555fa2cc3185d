"""
The SMAX adapter's speed (issue 9): env steps/s of random available actions over 16 copies, three ways.

- ``per_copy_loop``: one :class:`~sb3_fdmarl.envs.smax_v0.SmaxEnv` per copy, stepped one by one.
- ``batched``: the adapter's batched path (one jitted, vmapped JAX call per step, NumPy out), as the trainer uses it.
- ``jaxmarl_scan``: the simulator's own ceiling, JaxMARL's ``HeuristicEnemySMAX.step`` (its auto-reset included) with
  the random actions drawn in JAX, ``vmap`` over the copies and ``lax.scan`` over steps inside one jitted call:
  no adapter, no Python or NumPy per step.

The three are measured in turns (``repeats`` rounds, each of ``seconds / repeats`` per way) and reported as medians;
``batched_over_jaxmarl_scan`` is the median of the per-round ratios, which a busy machine disturbs less than the
rates themselves.
"""

import time
from collections.abc import Callable
from typing import Any

import numpy as np

SCAN_STEPS = 64
"""Env steps per copy in one call of the scanned JaxMARL stepper."""


def _env_stepper(env: Any, n_envs: int) -> Callable[[], int]:
    """One step of ``env`` (a batched SMAX env) with random available actions per call; returns the env steps done."""
    rng = np.random.default_rng(0)
    masks = env.reset(seed=0).action_masks

    def step() -> int:
        nonlocal masks
        masks = env.step({a: np.argmax(m * rng.random(m.shape), axis=1) for a, m in masks.items()}).action_masks
        return n_envs

    return step


def _jaxmarl_scan_stepper(scenario: str, n_envs: int) -> Callable[[], int]:
    """``SCAN_STEPS`` steps of ``n_envs`` JaxMARL copies in one jitted call per call; returns the env steps done."""
    import jax
    import jax.numpy as jnp
    from jaxmarl import make as make_jaxmarl
    from jaxmarl.environments.smax import map_name_to_scenario

    env = make_jaxmarl("HeuristicEnemySMAX", scenario=map_name_to_scenario(scenario))

    def one_step(carry: tuple[Any, Any], _: Any) -> tuple[tuple[Any, Any], None]:
        key, state = carry
        key, action_key, step_key = jax.random.split(key, 3)
        available = env.get_avail_actions(state)
        action_keys = jax.random.split(action_key, len(env.agents))
        actions = {
            agent: jax.random.categorical(agent_key, jnp.log(available[agent].astype(jnp.float32)))
            for agent, agent_key in zip(env.agents, action_keys, strict=True)
        }
        _, state, _, _, _ = env.step(step_key, state, actions)
        return (key, state), None

    def rollout(key: Any, state: Any) -> tuple[Any, Any]:
        return jax.lax.scan(one_step, (key, state), None, SCAN_STEPS)[0]

    run = jax.jit(jax.vmap(rollout))
    keys = jax.random.split(jax.random.PRNGKey(0), n_envs)
    carry = (keys, jax.vmap(env.reset)(keys)[1])

    def step() -> int:
        nonlocal carry
        carry = jax.block_until_ready(run(*carry))
        return n_envs * SCAN_STEPS

    return step


def _rate(step: Callable[[], int], seconds: float) -> float:
    steps, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        steps += step()
    return steps / (time.perf_counter() - start)


def adapter_speed(
    scenario: str, n_envs: int = 16, seconds: float = 9.0, repeats: int = 3, per_copy_loop: bool = True
) -> dict[str, float]:
    """
    Env steps/s (all copies) of the per-copy loop, the batched adapter and JaxMARL's own scanned stepping.

    :param scenario: an SMAX map name
    :param n_envs: env copies
    :param seconds: timed seconds per way, over all rounds
    :param repeats: rounds of the measurements in turn
    :param per_copy_loop: also measure the per-copy loop
    """
    from sb3_fdmarl.envs import make
    from sb3_fdmarl.envs.batched import ParallelEnvCopies, batched_env

    steppers = {}
    if per_copy_loop:
        steppers["per_copy_loop"] = _env_stepper(ParallelEnvCopies([make(f"smax-{scenario}") for _ in range(n_envs)]), n_envs)
    steppers["batched"] = _env_stepper(batched_env([make(f"smax-{scenario}") for _ in range(n_envs)]), n_envs)
    steppers["jaxmarl_scan"] = _jaxmarl_scan_stepper(scenario, n_envs)
    for step in steppers.values():  # compile
        for _ in range(3):
            step()
    rates: dict[str, list[float]] = {name: [] for name in steppers}
    for _ in range(repeats):
        for name, step in steppers.items():
            rates[name].append(_rate(step, seconds / repeats))
    speeds = {name: float(np.median(values)) for name, values in rates.items()}
    speeds["batched_over_jaxmarl_scan"] = float(np.median(np.divide(rates["batched"], rates["jaxmarl_scan"])))
    return speeds
