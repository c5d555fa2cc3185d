"""
How much each loss term of an agent's update pulls on its parameters: why a message policy gradient drowns the
grounded channel's autoencoder.

    python -m benchmarks.runners.gradient_split [--comm-coefs 0.1 0.01 0.001] [--r-env-weights 1.0 0.0] [--timesteps 50000]
        [--updates 10]

For each ``comm_coef`` and ``r_env_weight`` (the env reward's weight in the comm reward; 0: the influence alone), a
``fdmarl_grounded_influence`` team (grid_meet_v1-8x8, the zoo entry's settings, loop engine, seed 0) trains for
``--timesteps`` env steps; then on ``--updates`` further rollouts (not trained on) the gradient norm of each term of
agent ``alpha``'s loss over its policy parameters is taken alone: the action policy gradient, the value loss, the
message policy gradient (``comm_coef`` x its term) and the message autoencoder. The update clips the gradient of their
sum to ``max_grad_norm`` (0.5): a term's share of the step is its share of that sum.
"""

from __future__ import annotations

import argparse
import json
import statistics
from pathlib import Path

import torch as th
from stable_baselines3.common.callbacks import CallbackList

from benchmarks.common import RESULTS_DIR, provenance
from sb3_fdmarl import FDMARL
from sb3_fdmarl.envs import make
from sb3_fdmarl.learning_aids import masked_mean

OUT = RESULTS_DIR / "gradient_split_grounded_influence.json"
POLICY_KWARGS = dict(
    net_arch=[64, 64],
    learn_comm_std=False,
    comm_log_std_init=-3.0,
    message_sees_inbox=False,
    message_decoder_target="observation_and_action",
)


def collect_rollout(team: FDMARL) -> None:
    """
    Collect one rollout into every agent's buffer without training on it (the buffers keep their (T, E) layout).

    :param team: a team that has trained (its loggers and env state are set up)
    """
    callbacks = {agent_id: CallbackList([]) for agent_id in team.possible_agents}
    for agent_id, callback in callbacks.items():
        callback.init_callback(team.agents[agent_id])
    team.collect_rollouts(callbacks, team._init_callback(None))


def loss_terms(agent) -> dict[str, th.Tensor]:
    data = next(agent.rollout_buffer.get(batch_size=None))
    actions = data.actions.long().flatten()
    policy = agent.policy
    values, log_prob, _, _, comm_log_prob, _ = policy.evaluate_actions_and_messages(data.observations, actions, data.messages)
    mask, advantages = data.active, data.advantages
    if agent.normalize_advantage:
        advantages = (advantages - masked_mean(advantages, mask)) / (advantages[mask > 0].std() + 1e-8)
    reconstruction = policy.message_reconstruction_error(data.observations, actions, data.messages)
    return {
        "action_policy_gradient": -masked_mean(advantages * log_prob, mask),
        "value": agent.vf_coef * masked_mean((data.returns - values.flatten()) ** 2, mask),
        "message_policy_gradient": agent.comm_coef * -masked_mean(data.comm_advantages * comm_log_prob, mask),
        "message_autoencoder": agent.message_autoencoder_coef * masked_mean(reconstruction, mask),
    }


def gradient_norm(term: th.Tensor, parameters: list[th.Tensor]) -> float:
    grads = th.autograd.grad(term, parameters, retain_graph=True, allow_unused=True)
    return float(th.sqrt(sum((grad**2).sum() for grad in grads if grad is not None)))


def main() -> None:
    parser = argparse.ArgumentParser(prog=f"python -m {__spec__.name}", description=__doc__.splitlines()[1])
    parser.add_argument("--comm-coefs", type=float, nargs="+", default=[0.1, 0.01, 0.001])
    parser.add_argument("--r-env-weights", type=float, nargs="+", default=[1.0, 0.0])
    parser.add_argument("--timesteps", type=int, default=50_000)
    parser.add_argument("--updates", type=int, default=10)
    parser.add_argument("--out", type=Path, default=OUT)
    args = parser.parse_args()
    th.set_num_threads(1)
    cases = {}
    for comm_coef, r_env_weight in ((c, r) for r in args.r_env_weights for c in args.comm_coefs):
        case = f"comm_coef={comm_coef} r_env_weight={r_env_weight}"
        team = FDMARL(
            "MlpCommPolicy",
            lambda: make("grid_meet_v1-8x8", distance_reward="potential"),
            n_envs=16,
            comm_dim=16,
            influence_coef=1.0,
            seed=0,
            engine="loop",
            policy_kwargs=POLICY_KWARGS,
            agent_kwargs=dict(
                n_steps=8,
                comm_coef=comm_coef,
                r_env_weight=r_env_weight,
                message_autoencoder_coef=1.0,
                influence_target="action",
            ),
        )
        team.learn(args.timesteps)
        agent = team.agents["alpha"]
        parameters = [parameter for parameter in agent.policy.policy_parameters() if parameter.requires_grad]
        norms: dict[str, list[float]] = {}
        for _ in range(args.updates):
            collect_rollout(team)
            terms = loss_terms(agent)
            for name, term in terms.items():
                norms.setdefault(name, []).append(gradient_norm(term, parameters))
            norms.setdefault("sum", []).append(gradient_norm(sum(terms.values()), parameters))
        cases[case] = {name: statistics.median(values) for name, values in norms.items()}
        print(f"{case}: median gradient norms " + ", ".join(f"{k} {v:.3f}" for k, v in cases[case].items()))
    report = provenance.report_header("gradient_split", args)
    report.update(max_grad_norm=agent.max_grad_norm, policy_kwargs=POLICY_KWARGS, median_gradient_norms=cases)
    args.out.write_text(json.dumps(report, indent=2) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
