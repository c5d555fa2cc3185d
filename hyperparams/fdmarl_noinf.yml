# The paper's method without the influence reward (fdmarl_noinf): the message head follows the env reward only.
# influence_coef is 0 by definition and not an allowed key; every other value is fdmarl.yml's (tests/test_zoo.py checks).
# Keyed by env id; `default` is used for ids not listed (an entry replaces `default`, it is not merged).
# Keys: see zoo/hyperparams.py (python -m zoo.train reports the allowed keys on a typo); python -m zoo.train --list
# names the algos and env ids. The learner settings (budget, copies, rollout, learning rate) are each id's, the same in
# every algo's file; an entry is an UNTUNED starting point unless its comment gives a measurement.

default:
  n_timesteps: !!float 1e6
  policy: MlpCommPolicy
  n_envs: 16
  n_steps: 8
  learning_rate: !!float 7e-4
  gamma: 0.99
  ent_coef: 0.01
  comm_dim: 8
  policy_kwargs:
    net_arch: [64, 64]

grid_meet-8x8:
  n_timesteps: !!float 2e5
  policy: MlpCommPolicy
  n_envs: 16
  n_steps: 8
  learning_rate: !!float 7e-4
  gamma: 0.99
  ent_coef: 0.01
  comm_dim: 8
  policy_kwargs:
    net_arch: [64, 64]
  env_kwargs:
    distance_reward: true

grid_meet-16x16:
  n_timesteps: !!float 1e6
  policy: MlpCommPolicy
  n_envs: 16
  n_steps: 8
  learning_rate: !!float 7e-4
  gamma: 0.99
  ent_coef: 0.01
  comm_dim: 8
  policy_kwargs:
    net_arch: [64, 64]
  env_kwargs:
    distance_reward: true

grid_meet-32x32:
  n_timesteps: !!float 2e6
  policy: MlpCommPolicy
  n_envs: 16
  n_steps: 8
  learning_rate: !!float 7e-4
  gamma: 0.99
  ent_coef: 0.01
  comm_dim: 8
  policy_kwargs:
    net_arch: [64, 64]
  env_kwargs:
    distance_reward: true

grid_meet_v1-8x8:
  n_timesteps: !!float 3e5
  policy: MlpCommPolicy
  n_envs: 16
  n_steps: 8
  learning_rate: !!float 7e-4
  gamma: 0.99
  ent_coef: 0.01
  comm_dim: 8
  policy_kwargs:
    net_arch: [64, 64]
  env_kwargs:
    distance_reward: potential

grid_meet_v1-16x16:
  n_timesteps: !!float 1e6
  policy: MlpCommPolicy
  n_envs: 16
  n_steps: 8
  learning_rate: !!float 7e-4
  gamma: 0.99
  ent_coef: 0.01
  comm_dim: 8
  policy_kwargs:
    net_arch: [64, 64]
  env_kwargs:
    distance_reward: potential

grid_meet_v1-32x32:
  n_timesteps: !!float 2e6
  policy: MlpCommPolicy
  n_envs: 16
  n_steps: 8
  learning_rate: !!float 7e-4
  gamma: 0.99
  ent_coef: 0.01
  comm_dim: 8
  policy_kwargs:
    net_arch: [64, 64]
  env_kwargs:
    distance_reward: potential

traffic_junction-easy:
  n_timesteps: !!float 2e6
  policy: MlpCommPolicy
  n_envs: 16
  n_steps: 5
  learning_rate: lin_7e-4
  gamma: 0.99
  ent_coef: 0.01
  comm_dim: 8
  policy_kwargs:
    net_arch: [64, 64]
  arrival_curriculum:
    p_arrive: [0.1, 0.2]
    fraction: [0.125, 0.625]

traffic_junction-medium:
  n_timesteps: !!float 5e6
  policy: MlpCommPolicy
  n_envs: 16
  n_steps: 8
  learning_rate: lin_7e-4
  gamma: 0.99
  ent_coef: 0.01
  comm_dim: 8
  policy_kwargs:
    net_arch: [128, 128]
  arrival_curriculum:
    p_arrive: [0.02, 0.05]
    fraction: [0.125, 0.625]

traffic_junction-hard:
  n_timesteps: !!float 1e7
  policy: MlpCommPolicy
  n_envs: 16
  n_steps: 16
  learning_rate: lin_7e-4
  gamma: 0.99
  ent_coef: 0.01
  comm_dim: 18
  policy_kwargs:
    net_arch: [128, 128]
  arrival_curriculum:
    p_arrive: [0.03, 0.05]
    fraction: [0.125, 0.625]

traffic_junction_v1-easy:
  n_timesteps: !!float 2e6
  policy: MlpCommPolicy
  n_envs: 16
  n_steps: 10
  learning_rate: !!float 7e-4
  gamma: 0.99
  ent_coef: 0.01
  comm_dim: 8
  policy_kwargs:
    net_arch: [64, 64]
  arrival_curriculum:
    p_arrive: [0.1, 0.2]
    fraction: [0.125, 0.625]

traffic_junction_v1-medium:
  n_timesteps: !!float 5e6
  policy: MlpCommPolicy
  n_envs: 16
  n_steps: 10
  learning_rate: !!float 7e-4
  gamma: 0.99
  ent_coef: 0.01
  comm_dim: 8
  policy_kwargs:
    net_arch: [64, 64]
  arrival_curriculum:
    p_arrive: [0.02, 0.05]
    fraction: [0.125, 0.625]

traffic_junction_v1-hard:
  n_timesteps: !!float 1e7
  policy: MlpCommPolicy
  n_envs: 16
  n_steps: 10
  learning_rate: !!float 7e-4
  gamma: 0.99
  ent_coef: 0.01
  comm_dim: 18
  policy_kwargs:
    net_arch: [64, 64]
  arrival_curriculum:
    p_arrive: [0.03, 0.05]
    fraction: [0.125, 0.625]

cleanup:
  n_timesteps: !!float 5e7
  policy: MlpCommPolicy
  n_envs: 8
  n_steps: 20
  learning_rate: !!float 1e-4
  gamma: 0.99
  ent_coef: 0.001
  comm_dim: 8
  policy_kwargs:
    features_extractor_class: SmallCnnExtractor
    net_arch: []

simple_speaker_listener_v4:
  n_timesteps: !!float 1e6
  policy: MlpCommPolicy
  n_envs: 16
  n_steps: 5
  learning_rate: !!float 7e-4
  gamma: 0.95
  ent_coef: 0.01
  comm_dim: 8
  policy_kwargs:
    net_arch: [64, 64]

simple_reference_v3:
  n_timesteps: !!float 2e6
  policy: MlpCommPolicy
  n_envs: 16
  n_steps: 5
  learning_rate: !!float 7e-4
  gamma: 0.95
  ent_coef: 0.01
  comm_dim: 8
  policy_kwargs:
    net_arch: [64, 64]

simple_reference_v3-moves:
  n_timesteps: !!float 2e6
  policy: MlpCommPolicy
  n_envs: 16
  n_steps: 5
  learning_rate: !!float 7e-4
  gamma: 0.95
  ent_coef: 0.01
  comm_dim: 8
  policy_kwargs:
    net_arch: [64, 64]
  env_kwargs:
    local_ratio: 0.0

smax-3m:
  n_timesteps: !!float 5e6
  policy: MlpCommPolicy
  n_envs: 128
  n_steps: 16
  learning_rate: lin_0.004
  gamma: 0.99
  gae_lambda: 0.95
  ent_coef: 0.01
  comm_dim: 8
  policy_kwargs:
    net_arch: [64, 64]
  env_kwargs:
    timeout_terminates: true

smax-2s3z:
  n_timesteps: !!float 1e7
  policy: MlpCommPolicy
  n_envs: 128
  n_steps: 64
  learning_rate: lin_0.004
  gamma: 0.99
  gae_lambda: 0.95
  ent_coef: 0.001
  comm_dim: 8
  policy_kwargs:
    net_arch: [64, 64]
  env_kwargs:
    timeout_terminates: true

smax-5m_vs_6m:
  n_timesteps: !!float 5e6
  policy: MlpCommPolicy
  n_envs: 256
  n_steps: 16
  learning_rate: lin_0.004
  gamma: 0.99
  gae_lambda: 0.95
  ent_coef: 0.001
  comm_dim: 8
  policy_kwargs:
    net_arch: [64, 64]
  env_kwargs:
    timeout_terminates: true

smax-3s5z_vs_3s6z:
  n_timesteps: !!float 4e6
  policy: MlpCommPolicy
  n_envs: 256
  n_steps: 16
  learning_rate: lin_0.004
  gamma: 0.99
  gae_lambda: 0.95
  ent_coef: 0.001
  comm_dim: 8
  policy_kwargs:
    net_arch: [64, 64]
  env_kwargs:
    timeout_terminates: true

# grid_meet_v2, the paper's protocol (issue 50: Table V): the 3x3 window only, an LSTM over the last 4 steps;
# the other learner settings are grid_meet_v1's, UNTUNED. distance_reward: true gives the table's other column.
grid_meet_v2-8x8:
  n_timesteps: !!float 1e6
  policy: LstmCommPolicy
  n_envs: 16
  n_steps: 8
  learning_rate: !!float 7e-4
  gamma: 0.99
  ent_coef: 0.01
  comm_dim: 8
  policy_kwargs:
    net_arch: [64, 64]
  env_kwargs:
    distance_reward: false

grid_meet_v2-16x16:
  n_timesteps: !!float 2e6
  policy: LstmCommPolicy
  n_envs: 16
  n_steps: 8
  learning_rate: !!float 7e-4
  gamma: 0.99
  ent_coef: 0.01
  comm_dim: 8
  policy_kwargs:
    net_arch: [64, 64]
  env_kwargs:
    distance_reward: false

grid_meet_v2-32x32:
  n_timesteps: !!float 3e6
  policy: LstmCommPolicy
  n_envs: 16
  n_steps: 8
  learning_rate: !!float 7e-4
  gamma: 0.99
  ent_coef: 0.01
  comm_dim: 8
  policy_kwargs:
    net_arch: [64, 64]
  env_kwargs:
    distance_reward: false
