# FD-MARL, the paper's method (fdmarl): each agent's message head is trained by a policy gradient on its comm reward,
# the env reward plus influence_coef times the influence of its message on the partners' next messages (eq. (2)),
# estimated with its own model of the others' communication. The paper's architecture on every id: messages of
# comm_dim 8 (18 on TJ hard) that read the inbox, a trained message std.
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
  influence_coef: 0.1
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
  influence_coef: 1.0  # the value benchmarks.runners.grid_meet uses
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
  influence_coef: 0.1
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
  influence_coef: 0.1
  policy_kwargs:
    net_arch: [64, 64]
  env_kwargs:
    distance_reward: true

# Measured (benchmarks.runners.communication, 1M env steps, success %, seeds 0 / 1 / 2): influence_coef 0.1: 78.0 / 89.0 / 86.0,
# 1.0: 86.0 / 91.0 / 92.5.
grid_meet_v1-8x8:
  n_timesteps: !!float 3e5
  policy: MlpCommPolicy
  n_envs: 16
  n_steps: 8
  learning_rate: !!float 7e-4
  gamma: 0.99
  ent_coef: 0.01
  comm_dim: 8
  influence_coef: 0.1
  policy_kwargs:
    net_arch: [64, 64]
  env_kwargs:
    distance_reward: potential

# Measured (benchmarks.runners.communication -params influence_coef:X, 1M env steps, success %): 0: 42.0 (seed 0),
# 0.1: 53.0 / 53.0 / 39.0, 1.0: 57.5 / 57.5 / 57.0, 3.0: 61.5 / 52.5, 10: 25.5 (seed 0).
grid_meet_v1-16x16:
  n_timesteps: !!float 1e6
  policy: MlpCommPolicy
  n_envs: 16
  n_steps: 8
  learning_rate: !!float 7e-4
  gamma: 0.99
  ent_coef: 0.01
  comm_dim: 8
  influence_coef: 0.1
  policy_kwargs:
    net_arch: [64, 64]
  env_kwargs:
    distance_reward: potential

# Measured: 16.0 % success at 2M env steps, seed 0 (content value 15.5 points).
grid_meet_v1-32x32:
  n_timesteps: !!float 2e6
  policy: MlpCommPolicy
  n_envs: 16
  n_steps: 8
  learning_rate: !!float 7e-4
  gamma: 0.99
  ent_coef: 0.01
  comm_dim: 8
  influence_coef: 0.1
  policy_kwargs:
    net_arch: [64, 64]
  env_kwargs:
    distance_reward: potential

# Traffic Junction: fixed-length episodes (20 / 40 / 80 steps); one rollout covers a fifth of an episode.
# arrival_curriculum: the arrival rate rises from p_arrive[0] to p_arrive[1] over that fraction of training
# (IC3Net raises it from epoch 250 to 1250 of 2000), and evaluation (eval callback, zoo.enjoy) runs at p_arrive[1].
traffic_junction-easy:
  n_timesteps: !!float 2e6
  policy: MlpCommPolicy
  n_envs: 16
  n_steps: 5
  learning_rate: lin_7e-4
  gamma: 0.99
  ent_coef: 0.01
  comm_dim: 8
  influence_coef: 0.1
  policy_kwargs:
    net_arch: [64, 64]
  arrival_curriculum:  # as benchmarks.runners.traffic_junction; the zoo evaluates at the final rate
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
  influence_coef: 0.1
  policy_kwargs:
    net_arch: [128, 128]
  arrival_curriculum:  # as benchmarks.runners.traffic_junction; the zoo evaluates at the final rate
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
  influence_coef: 0.1
  policy_kwargs:
    net_arch: [128, 128]
  arrival_curriculum:  # as benchmarks.runners.traffic_junction; the zoo evaluates at the final rate
    p_arrive: [0.03, 0.05]
    fraction: [0.125, 0.625]

# Measured (benchmarks.runners.communication's settings, evaluated at p_arrive 0.2, success %, content value in
# points): 2M 52.0 / 57.0 (0.5 / 0); 5M 66.5 / 62.5 / 56.5 (0 / 1 / 0); influence_coef 1.0 at 5M: 57.0.
traffic_junction_v1-easy:
  n_timesteps: !!float 2e6
  policy: MlpCommPolicy
  n_envs: 16
  n_steps: 10
  learning_rate: !!float 7e-4
  gamma: 0.99
  ent_coef: 0.01
  comm_dim: 8
  influence_coef: 0.1
  policy_kwargs:
    net_arch: [64, 64]
  arrival_curriculum:
    p_arrive: [0.1, 0.2]
    fraction: [0.125, 0.625]

# Measured (2M env steps, evaluated at p_arrive 0.05, seeds 0 / 1): 71.0 / 78.0 % (content 0 / 0).
traffic_junction_v1-medium:
  n_timesteps: !!float 5e6
  policy: MlpCommPolicy
  n_envs: 16
  n_steps: 10
  learning_rate: !!float 7e-4
  gamma: 0.99
  ent_coef: 0.01
  comm_dim: 8
  influence_coef: 0.1
  policy_kwargs:
    net_arch: [64, 64]
  arrival_curriculum:
    p_arrive: [0.02, 0.05]
    fraction: [0.125, 0.625]

# comm_dim 18, the paper's longer message; not measured on hard.
traffic_junction_v1-hard:
  n_timesteps: !!float 1e7
  policy: MlpCommPolicy
  n_envs: 16
  n_steps: 10
  learning_rate: !!float 7e-4
  gamma: 0.99
  ent_coef: 0.01
  comm_dim: 18
  influence_coef: 0.1
  policy_kwargs:
    net_arch: [64, 64]
  arrival_curriculum:
    p_arrive: [0.03, 0.05]
    fraction: [0.125, 0.625]

# Cleanup: 15x15x3 uint8 images; SmallCnnExtractor is the reference network scale (one 3x3 conv with 6 filters,
# two 32-unit layers), so the policy adds no further layers (net_arch: []).
cleanup:
  n_timesteps: !!float 5e7
  policy: MlpCommPolicy
  n_envs: 8
  n_steps: 20
  learning_rate: !!float 1e-4
  gamma: 0.99
  ent_coef: 0.001
  comm_dim: 8
  influence_coef: 0.1
  policy_kwargs:
    features_extractor_class: SmallCnnExtractor
    net_arch: []

# Measured (1M env steps, team return over 200 episodes, seeds 0 / 1): -33.36 / -34.29 (content -0.2 / -0.3).
simple_speaker_listener_v4:
  n_timesteps: !!float 1e6
  policy: MlpCommPolicy
  n_envs: 16
  n_steps: 5
  learning_rate: !!float 7e-4
  gamma: 0.95
  ent_coef: 0.01
  comm_dim: 8
  influence_coef: 0.1
  policy_kwargs:
    net_arch: [64, 64]

# Measured (2M env steps, seed 0): return -36.15 (influence_coef 1.0: -35.88), content value ~0.
simple_reference_v3:
  n_timesteps: !!float 2e6
  policy: MlpCommPolicy
  n_envs: 16
  n_steps: 5
  learning_rate: !!float 7e-4
  gamma: 0.95
  ent_coef: 0.01
  comm_dim: 8
  influence_coef: 0.1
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
  influence_coef: 0.1
  policy_kwargs:
    net_arch: [64, 64]
  env_kwargs:
    local_ratio: 0.0

# SMAC scenarios through JaxMARL's SMAX (pip install "sb3_fdmarl[smax]"; 2c_vs_64zg has no SMAX counterpart).
# Learner settings (README, "SMAX learner settings"): 256 copies, n_steps 16, linear learning-rate decay from 4e-3,
# GAE 0.95, entropy 0.001; on 2s3z 128 copies x 64 steps (its entry); on 3m 128 copies, entropy 0.01 and 5M env steps (independent A2C 84.2 % over five seeds, 77.8 %
# at 2M, 71.2 % with the old 2M entry, 500 episodes each; entropy 0.01 on 2s3z learned nothing). Every entry ends a battle at the time limit as
# a termination (timeout_terminates: independent A2C on 2s3z 73 % at 5M against 36 % with the bootstrapped truncation,
# seed 0); untuned on 5m_vs_6m (5M, three seeds: independent A2C wins 25.7 %, FD-MARL 2.0 %) and
# 3s5z_vs_3s6z (4M: FD-MARL 0 % on three seeds, independent A2C 0 % on three; 2M: both 0 %). Invalid actions are masked. Both learners use the same settings.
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
  influence_coef: 0.1
  policy_kwargs:
    net_arch: [64, 64]
  env_kwargs:
    timeout_terminates: true

smax-2s3z:
  # 128 copies x 64 steps per update (README, "SMAX 2s3z: 64-step rollouts"): independent A2C 100 / 22 / 42 / 99 / 96 %
  # over seeds 0-4 (mean 71.8 %) against 73 / 88 / 27 / 23 / 28 % with 256 x 16 (47.8 %); paired gain 24 +- 25 points.
  # 10M env steps (README, "SMAX 2s3z at 10M env steps"), learning rate decaying over 10M, seeds 0-4: FD-MARL
  # 100 / 98 / 99 / 68 / 99 % (92.8 %), independent A2C 98 / 100 / 100 / 100 / 63 % (92.2 %).
  n_timesteps: !!float 1e7
  policy: MlpCommPolicy
  n_envs: 128
  n_steps: 64
  learning_rate: lin_0.004
  gamma: 0.99
  gae_lambda: 0.95
  ent_coef: 0.001
  comm_dim: 8
  influence_coef: 0.1
  policy_kwargs:
    net_arch: [64, 64]
  env_kwargs:
    timeout_terminates: true

smax-5m_vs_6m:
  # 5M env steps (README, "SMAX 5m_vs_6m at 5M env steps"), learning rate decaying over 5M, seeds 0-2: FD-MARL
  # 4 / 2 / 0 % (2.0 %), independent A2C 60 / 14 / 3 % (25.7 %); at 2M 0 % and 4.0 %.
  n_timesteps: !!float 5e6
  policy: MlpCommPolicy
  n_envs: 256
  n_steps: 16
  learning_rate: lin_0.004
  gamma: 0.99
  gae_lambda: 0.95
  ent_coef: 0.001
  comm_dim: 8
  influence_coef: 0.1
  policy_kwargs:
    net_arch: [64, 64]
  env_kwargs:
    timeout_terminates: true

smax-3s5z_vs_3s6z:
  # 4M env steps (README, "SMAX 3s5z_vs_3s6z at 4M env steps"), learning rate decaying over 4M, seeds 0-2: FD-MARL
  # 0 / 0 / 0 %, independent A2C 0 / 0 / 0 %; at 2M both learners 0 %.
  n_timesteps: !!float 4e6
  policy: MlpCommPolicy
  n_envs: 256
  n_steps: 16
  learning_rate: lin_0.004
  gamma: 0.99
  gae_lambda: 0.95
  ent_coef: 0.001
  comm_dim: 8
  influence_coef: 0.1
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
  influence_coef: 0.1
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
  influence_coef: 0.1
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
  influence_coef: 0.1
  policy_kwargs:
    net_arch: [64, 64]
  env_kwargs:
    distance_reward: false
