"""
Shared or separate actor and critic LSTMs in ``LstmCommPolicy``: success on grid_meet_v1 8x8 during training.

    python -m benchmarks.runners.lstm_sharing [--timesteps 200000] [--every 50000] [--seed 0] [--episodes 50]

Trains an FD-MARL team (comm 8, influence 1.0, 16 env copies, n_steps 8, net [64, 64], the windowed LSTM) with
``share_features_extractor=True`` (one LSTM for actor and critic) and with ``False`` (the default: one each), and
evaluates deterministic success with live messages and the content value every ``--every`` env steps on the same
``--episodes`` episodes. Writes ``benchmarks/results/lstm_sharing.json``.
"""

import argparse
import json
import time
from pathlib import Path

import torch as th

from benchmarks.common import RESULTS_DIR
from benchmarks.common.provenance import git_commit, machine_info
from sb3_fdmarl import FDMARL
from sb3_fdmarl.envs.grid_meet_v1 import parallel_env
from sb3_fdmarl.evaluation import channel_values

DEFAULT_OUTPUT = RESULTS_DIR / "lstm_sharing.json"


def main() -> None:
    parser = argparse.ArgumentParser(prog=f"python -m {__spec__.name}", description=__doc__.strip().splitlines()[0])
    parser.add_argument("--timesteps", type=int, default=200_000)
    parser.add_argument("--every", type=int, default=50_000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--episodes", type=int, default=50)
    parser.add_argument("--out", type=Path, default=DEFAULT_OUTPUT)
    args = parser.parse_args()
    th.set_num_threads(1)
    report = {"benchmark": "lstm_sharing", "commit": git_commit(), "machine": machine_info(torch_threads_per_worker=1)}
    report["settings"] = {key: str(value) for key, value in vars(args).items()}
    report["curves"] = {}

    def env_fn():
        return parallel_env(size=8, distance_reward="potential")

    for share in (True, False):
        start = time.perf_counter()
        team = FDMARL(
            "LstmCommPolicy",
            env_fn,
            n_envs=16,
            seed=args.seed,
            comm_dim=8,
            influence_coef=1.0,
            policy_kwargs=dict(net_arch=[64, 64], share_features_extractor=share),
            agent_kwargs=dict(n_steps=8, learning_rate=7e-4, gamma=0.99, ent_coef=0.01),
        )
        curve = []
        while team.num_timesteps < args.timesteps:
            team.learn(args.every, reset_num_timesteps=False)
            values = channel_values(team, env_fn, n_episodes=args.episodes, seed=10**6)
            point = {"env_steps": team.num_timesteps, "success": values["live"], "content_value": values["content_value"]}
            curve.append(point)
            print(f"share_features_extractor={share}: {curve[-1]}", flush=True)
        wall_s = round(time.perf_counter() - start)
        report["curves"][f"share_features_extractor={share}"] = {"points": curve, "wall_s": wall_s}
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(report, indent=2) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
