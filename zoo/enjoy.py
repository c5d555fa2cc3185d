"""
Load a team trained by ``zoo.train``, evaluate it and optionally record an episode as a GIF.

Example::

    python -m zoo.enjoy --algo fdmarl --env grid_meet-8x8 -f logs --exp-id 0 --n-episodes 20 --render-gif meet.gif
"""

import json
import os
import sys

import numpy as np
import torch as th
from PIL import Image

from sb3_fdmarl import FDMARL, evaluate_team
from sb3_fdmarl.team import EnvFn
from zoo.callbacks import latest_checkpoint
from zoo.envs import AtCurriculumEnd, curriculum_env_fn, make_env_fn
from zoo.exp_manager import BEST_TEAM_FOLDER, CHECKPOINT_FOLDER, EVAL_SEED_OFFSET, TEAM_FOLDER
from zoo.hyperparams import ALGOS, curriculum_arguments, validate
from zoo.run_folder import MAX_RUN_SEED
from zoo.utils import RESTORE_HINT, ArgumentParser, StoreDict, ZooError, device_error, get_latest_run_id, read_run_file

EVALUATION_KEYS = ("n_timesteps", "env_kwargs", "arrival_curriculum")
"""The keys of a run's ``config.yml`` that its evaluation reads."""


def parse_args(argv: list[str] | None = None):
    """Command-line arguments of ``python -m zoo.enjoy``."""
    parser = ArgumentParser(prog="python -m zoo.enjoy", description=__doc__.splitlines()[1])
    parser.add_argument("--algo", choices=ALGOS, required=True)
    parser.add_argument("--env", required=True, help="environment id of sb3_fdmarl.envs.registry")
    parser.add_argument("-f", "--log-folder", default="logs", help="log folder given to zoo.train")
    parser.add_argument("--exp-id", type=int, default=0, help="run N of logs/<algo>/<env>_<N> (0: the latest)")
    parser.add_argument("--n-episodes", type=int, default=10, help="evaluation episodes")
    parser.add_argument("--n-envs", type=int, default=1, help="env copies that play the episodes side by side")
    parser.add_argument("--seed", type=int, default=None, help="seed of the first episode (default: the run's eval seed)")
    parser.add_argument("--stochastic", action="store_true", help="sample actions and messages instead of using the modes")
    parser.add_argument("--load-best", action="store_true", help="load best_team/ instead of team/")
    parser.add_argument("--load-checkpoint", type=int, metavar="STEPS", help="load checkpoints/team_<STEPS>_steps/")
    parser.add_argument("--load-last-checkpoint", action="store_true", help="load the newest checkpoint")
    parser.add_argument("--env-kwargs", nargs="+", action=StoreDict, default={}, help="override the run's env kwargs: k:v ...")
    parser.add_argument("--render-gif", default=None, metavar="PATH", help="record one episode (rgb_array) as a GIF")
    parser.add_argument("--fps", type=int, default=5, help="frames per second of the GIF")
    parser.add_argument("--json", default=None, metavar="PATH", help="write the evaluation summary as JSON")
    parser.add_argument("--device", default="cpu")
    args = parser.parse_args(argv)
    if args.n_episodes < 1:
        parser.error("--n-episodes must be >= 1")
    if args.n_envs < 1:
        parser.error("--n-envs must be >= 1")
    if args.seed is not None and args.seed < 0:
        parser.error(f"--seed must be an integer >= 0, got {args.seed}")
    if args.fps < 1:
        parser.error(f"--fps must be an integer >= 1, got {args.fps}")
    if (message := device_error(args.device)) is not None:
        parser.error(message)
    if sum([args.load_best, args.load_checkpoint is not None, args.load_last_checkpoint]) > 1:
        parser.error("use at most one of --load-best, --load-checkpoint, --load-last-checkpoint")
    return args


def find_run_folder(log_folder: str, algo: str, env_id: str, exp_id: int) -> str:
    """``<log_folder>/<algo>/<env>_<exp_id>`` (the latest run when ``exp_id`` is 0)."""
    log_path = os.path.join(log_folder, algo)
    if exp_id == 0:
        exp_id = get_latest_run_id(log_path, env_id)
        if exp_id == 0:
            raise ZooError(f"no run of {algo} on {env_id} in {log_path}")
    run_folder = os.path.join(log_path, f"{env_id}_{exp_id}")
    if not os.path.isdir(run_folder):
        raise ZooError(f"{run_folder} does not exist")
    return run_folder


def run_config(run_folder: str, algo: str, env_id: str) -> dict:
    """
    The hyperparameters a run trained with (its ``<env>/config.yml``), checked where its evaluation reads them.

    :param run_folder: ``logs/<algo>/<env>_<N>``
    :param algo: the run's algo
    :param env_id: the run's env id
    :raises ZooError: naming the file, when it is not valid YAML, not a mapping or holds a bad evaluation setting
    """
    path = os.path.join(run_folder, env_id, "config.yml")
    hyperparams = read_run_file(path)
    try:
        validate({key: hyperparams[key] for key in EVALUATION_KEYS if key in hyperparams}, algo, path)
    except ZooError as error:
        raise ZooError(f"{error}: {RESTORE_HINT}") from None
    return hyperparams


def run_seed(run_folder: str, env_id: str) -> int:
    """
    The seed a run trained with (``seed`` of its ``<env>/args.yml``).

    :param run_folder: ``logs/<algo>/<env>_<N>``
    :param env_id: the run's env id
    :raises ZooError: naming the file, when it is not valid YAML, not a mapping or has no valid seed
    """
    path = os.path.join(run_folder, env_id, "args.yml")
    seed = read_run_file(path, required=["seed"])["seed"]
    if not isinstance(seed, int) or isinstance(seed, bool) or not 0 <= seed <= MAX_RUN_SEED:
        raise ZooError(f"{path}: seed must be an integer in [0, {MAX_RUN_SEED}], got {seed!r}: {RESTORE_HINT}")
    return seed


def team_folder(run_folder: str, args) -> str:
    """The team folder of the run that the ``--load-*`` options select."""
    if args.load_best:
        folder = os.path.join(run_folder, BEST_TEAM_FOLDER)
    elif args.load_checkpoint is not None:
        folder = os.path.join(run_folder, CHECKPOINT_FOLDER, f"team_{args.load_checkpoint}_steps")
    elif args.load_last_checkpoint:
        checkpoint = latest_checkpoint(os.path.join(run_folder, CHECKPOINT_FOLDER))
        if checkpoint is None:
            raise ZooError(f"{run_folder} has no checkpoint")
        folder = checkpoint[1]
    else:
        folder = os.path.join(run_folder, TEAM_FOLDER)
    if not os.path.isfile(os.path.join(folder, "manifest.json")):
        raise ZooError(f"no saved team in {folder}")
    return folder


def evaluation_env(env_id: str, hyperparams: dict, env_kwargs: dict) -> tuple[EnvFn, dict, bool]:
    """
    The evaluation env factory of a run: its config's env kwargs (with ``arrival_curriculum``'s ``p_arrive``) updated
    by ``env_kwargs``, at the end of the arrival curriculum when the run trained with one, as the training's own
    evaluations were.

    :return: ``(env_fn, env kwargs, whether the envs are set to the end of their curriculum)``
    """
    run_kwargs, curriculum = curriculum_arguments(hyperparams, int(hyperparams.get("n_timesteps", 1)))
    kwargs = {**run_kwargs, **env_kwargs}
    env_fn = make_env_fn(env_id, kwargs)
    if curriculum is None:
        return env_fn, kwargs, False
    return curriculum_env_fn(env_id, env_fn), kwargs, True


def record_episode(team: FDMARL, env, seed: int, deterministic: bool) -> list[np.ndarray]:
    """Frames (``env.render()`` in ``rgb_array`` mode) of one episode, the reset frame first."""
    observations, infos = env.reset(seed=seed)
    frames = [env.render()]
    inbox = None
    episode_start = True
    while env.agents:
        acting = {a: observations[a] for a in env.agents if a in observations and infos.get(a, {}).get("alive", True)}
        actions, inbox = team.predict(acting, inbox, deterministic=deterministic, episode_start=episode_start)
        for agent_id in env.agents:
            actions.setdefault(agent_id, env.action_space(agent_id).sample())
        observations, _, _, _, infos = env.step(actions)
        frames.append(env.render())
        episode_start = False
    env.close()
    return frames


def save_gif(frames: list[np.ndarray], path: str, fps: int) -> None:
    """Write ``frames`` (H x W x 3 uint8 arrays) as a looping GIF with Pillow."""
    images = [Image.fromarray(np.asarray(frame, dtype=np.uint8)) for frame in frames]
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    images[0].save(path, save_all=True, append_images=images[1:], duration=max(1000 // fps, 1), loop=0)


def main(argv: list[str] | None = None) -> int:
    """Run ``python -m zoo.enjoy``; user errors are printed on one line and give exit code 2."""
    args = parse_args(argv)
    th.set_num_threads(1)
    for path in (args.json, args.render_gif):  # before the evaluation, not after it
        if path is not None:
            os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    try:
        run_folder = find_run_folder(args.log_folder, args.algo, args.env, args.exp_id)
        hyperparams = run_config(run_folder, args.algo, args.env)
        seed = run_seed(run_folder, args.env) + EVAL_SEED_OFFSET if args.seed is None else args.seed
        env_fn, env_kwargs, at_curriculum_end = evaluation_env(args.env, hyperparams, args.env_kwargs)
        folder = team_folder(run_folder, args)
        try:
            team = FDMARL.load(folder, env_fn, n_envs=1, device=args.device)
        except ValueError as error:
            raise ZooError(f"cannot load {folder}: {error}") from None
        results = evaluate_team(
            team, env_fn, n_episodes=args.n_episodes, deterministic=not args.stochastic, seed=seed, n_envs=args.n_envs
        )
        if args.render_gif is not None:
            render_env_fn = make_env_fn(args.env, env_kwargs, render_mode="rgb_array")
            render_env = (AtCurriculumEnd(render_env_fn) if at_curriculum_end else render_env_fn)()
            save_gif(record_episode(team, render_env, seed, not args.stochastic), args.render_gif, args.fps)
    except ZooError as error:
        print(f"python -m zoo.enjoy: error: {error}", file=sys.stderr)
        return 2
    returns = results["episode_return"]
    where = " at the end of its arrival curriculum" if at_curriculum_end else ""
    print(f"Team {folder} ({team.num_timesteps} steps) on {args.env}{where}, {results['n_episodes']} episodes")
    print(f"team return: {returns['mean']:.2f} +/- {returns['std']:.2f}")
    for agent_id, agent_returns in results["agent_returns"].items():
        print(f"  {agent_id} return: {agent_returns['mean']:.2f} +/- {agent_returns['std']:.2f}")
    for name, summary in results["metrics"].items():
        print(f"{name}: {summary['mean']:.4f} +/- {summary['std']:.4f} ({summary['n']} episodes)")
    if args.json is not None:
        with open(args.json, "w") as file:
            header = {"team": folder, "num_timesteps": team.num_timesteps, "seed": seed, "env_kwargs": env_kwargs}
            json.dump({**header, "at_curriculum_end": at_curriculum_end, **results}, file, indent=2)
    if args.render_gif is not None:
        print(f"GIF written to {args.render_gif}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
