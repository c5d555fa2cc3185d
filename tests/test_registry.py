import os
import subprocess
import sys
from pathlib import Path

import pettingzoo
import pytest

import sb3_fdmarl
from sb3_fdmarl.envs import make, register, registered_ids
from sb3_fdmarl.envs.cleanup_v0 import CleanupEnv
from sb3_fdmarl.envs.traffic_junction_v0 import TrafficJunctionEnv
from sb3_fdmarl.envs.traffic_junction_v1 import TrafficJunctionV1Env

EXPECTED_IDS = {
    "traffic_junction-easy",
    "traffic_junction-medium",
    "traffic_junction-hard",
    "traffic_junction_v1-easy",
    "traffic_junction_v1-medium",
    "traffic_junction_v1-hard",
    "cleanup",
    "grid_meet-8x8",
    "grid_meet-16x16",
    "grid_meet-32x32",
    "grid_meet_v1-8x8",
    "grid_meet_v1-16x16",
    "grid_meet_v1-32x32",
    "simple_speaker_listener_v4",
    "simple_reference_v3",
}


def test_registered_ids():
    ids = registered_ids()
    assert set(ids) >= EXPECTED_IDS
    assert ids == sorted(ids)


@pytest.mark.parametrize("difficulty, n_cars", [("easy", 5), ("medium", 10), ("hard", 20)])
def test_make_traffic_junction(difficulty, n_cars):
    env = make(f"traffic_junction-{difficulty}")
    assert isinstance(env, TrafficJunctionEnv)
    assert env.difficulty == difficulty and len(env.possible_agents) == n_cars


@pytest.mark.parametrize("difficulty, n_cars", [("easy", 5), ("medium", 10), ("hard", 20)])
def test_make_traffic_junction_v1(difficulty, n_cars):
    env = make(f"traffic_junction_v1-{difficulty}")
    assert isinstance(env, TrafficJunctionV1Env) and env.metadata["name"] == "traffic_junction_v1"
    assert env.difficulty == difficulty and len(env.possible_agents) == n_cars
    assert not isinstance(make(f"traffic_junction-{difficulty}"), TrafficJunctionV1Env), "the v0 ids keep v0"
    assert pettingzoo.make("parallel", f"sb3_fdmarl/traffic_junction_v1-{difficulty}").difficulty == difficulty


def test_make_passes_and_overrides_kwargs():
    env = make("traffic_junction-easy", vision=1, p_arrive=(0.2, 0.2))
    assert env.vision == 1 and env.arrival_rate == 0.2
    assert make("traffic_junction-hard", difficulty="easy").difficulty == "easy"
    env = make("cleanup", n_agents=3, max_cycles=50)
    assert isinstance(env, CleanupEnv) and env.possible_agents == ["agent_0", "agent_1", "agent_2"]
    assert env.max_cycles == 50


def test_ids_live_in_pettingzoo_registry():
    env = pettingzoo.make("parallel", "sb3_fdmarl/traffic_junction-medium")
    assert isinstance(env, TrafficJunctionEnv) and env.difficulty == "medium"


def test_unknown_id_suggests_close_matches():
    with pytest.raises(ValueError, match="traffic_junction-hrad") as error:
        make("traffic_junction-hrad")
    message = str(error.value)
    assert "Did you mean 'traffic_junction-hard'" in message
    assert "cleanup" in message, "lists the registered ids"
    with pytest.raises(ValueError, match="Unknown environment id 'zzz'"):
        make("zzz")


def test_register_custom_env():
    register("traffic_junction-easy-long", "sb3_fdmarl.envs.traffic_junction_v0:parallel_env", max_steps=100)
    assert "traffic_junction-easy-long" in registered_ids()
    assert make("traffic_junction-easy-long").max_steps == 100
    register("cleanup-duo", lambda **kwargs: CleanupEnv(n_agents=2, **kwargs))
    assert len(make("cleanup-duo", max_cycles=10).possible_agents) == 2
    with pytest.raises(ValueError, match="already registered"):
        register("cleanup", "sb3_fdmarl.envs.cleanup_v0:parallel_env")
    with pytest.raises(ValueError, match="module:function"):
        register("broken", "sb3_fdmarl.envs.cleanup_v0.parallel_env")


def test_missing_package_raises_import_error():
    register("missing-package", "no_such_package_xyz.envs:parallel_env")
    with pytest.raises(ImportError, match="missing-package"):
        make("missing-package")


def test_registry_import_is_lazy():
    code = (
        "import sys, sb3_fdmarl.envs.registry\n"
        "lazy = ('mpe2', 'sb3_fdmarl.envs.grid_meet_v0', 'sb3_fdmarl.envs.grid_meet_v1', 'sb3_fdmarl.envs.cleanup_v0')\n"
        "lazy = [m for m in lazy if m in sys.modules]\n"
        "assert not lazy, lazy\n"
    )
    package_root = str(Path(sb3_fdmarl.__file__).resolve().parents[1])
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([package_root, os.environ.get("PYTHONPATH", "")])}
    subprocess.run([sys.executable, "-c", code], check=True, env=env)


def test_make_mpe2_envs():
    pytest.importorskip("mpe2")
    env = make("simple_speaker_listener_v4")
    env.reset(seed=0)
    assert [env.observation_space(a).shape for a in env.agents] == [(3,), (11,)]
    assert [env.action_space(a).n for a in env.agents] == [3, 5]
    env = make("simple_reference_v3")
    env.reset(seed=0)
    assert {env.action_space(a).n for a in env.agents} == {50}
    assert {env.observation_space(a).shape for a in env.agents} == {(21,)}
