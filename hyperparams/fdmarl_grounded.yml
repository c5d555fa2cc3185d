# The grounded channel (fdmarl_grounded): each message is its sender's own code of its observation, trained by the
# sender's own decoder reconstructing that observation from it (message autoencoder, Lin et al. 2021), sent almost
# noise-free (std exp(-3)) by a head that does not read the inbox; no message policy gradient (comm_coef 0), so no
# influence reward is estimated.
# Keyed by env id; `default` is used for ids not listed (an entry replaces `default`, it is not merged).
# Keys: see zoo/hyperparams.py (python -m zoo.train reports the allowed keys on a typo); python -m zoo.train --list
# names the algos and env ids. The learner settings (budget, copies, rollout, learning rate) are each id's, the same in
# every algo's file; an entry is an UNTUNED starting point unless its comment gives a measurement.

# `default` (since 2026-12-18): the grounded channel of the traffic_junction_v1-easy and grid_meet_v1 entries, the
#   best measured combination on the three benchmark tasks where a channel pays (README, "Headline"; since, also on
#   simple_reference_v3-moves and, with a factored action head, simple_reference_v3, below). Each message is its sender's
#   own code of its observation (message autoencoder, std fixed at exp(-3), no message policy gradient), 16 dims: an
#   env whose observation needs more should raise comm_dim.
# The paper's method on this id: --algo fdmarl (hyperparams/fdmarl.yml).
default:
  n_timesteps: !!float 1e6
  policy: MlpCommPolicy
  n_envs: 16
  n_steps: 8
  learning_rate: !!float 7e-4
  gamma: 0.99
  ent_coef: 0.01
  comm_dim: 16
  comm_coef: 0.0
  message_autoencoder_coef: 1.0
  policy_kwargs:
    net_arch: [64, 64]
    learn_comm_std: false
    comm_log_std_init: -3.0
    message_sees_inbox: false

# UNTUNED: this id's learner settings with the grounded channel (not measured).
grid_meet-8x8:
  n_timesteps: !!float 2e5
  policy: MlpCommPolicy
  n_envs: 16
  n_steps: 8
  learning_rate: !!float 7e-4
  gamma: 0.99
  ent_coef: 0.01
  comm_dim: 16
  comm_coef: 0.0
  message_autoencoder_coef: 1.0
  policy_kwargs:
    net_arch: [64, 64]
    learn_comm_std: false
    comm_log_std_init: -3.0
    message_sees_inbox: false
  env_kwargs:
    distance_reward: true

# UNTUNED: this id's learner settings with the grounded channel (not measured).
grid_meet-16x16:
  n_timesteps: !!float 1e6
  policy: MlpCommPolicy
  n_envs: 16
  n_steps: 8
  learning_rate: !!float 7e-4
  gamma: 0.99
  ent_coef: 0.01
  comm_dim: 16
  comm_coef: 0.0
  message_autoencoder_coef: 1.0
  policy_kwargs:
    net_arch: [64, 64]
    learn_comm_std: false
    comm_log_std_init: -3.0
    message_sees_inbox: false
  env_kwargs:
    distance_reward: true

# UNTUNED: this id's learner settings with the grounded channel (not measured).
grid_meet-32x32:
  n_timesteps: !!float 2e6
  policy: MlpCommPolicy
  n_envs: 16
  n_steps: 8
  learning_rate: !!float 7e-4
  gamma: 0.99
  ent_coef: 0.01
  comm_dim: 16
  comm_coef: 0.0
  message_autoencoder_coef: 1.0
  policy_kwargs:
    net_arch: [64, 64]
    learn_comm_std: false
    comm_log_std_init: -3.0
    message_sees_inbox: false
  env_kwargs:
    distance_reward: true

# grid_meet_v1: episodes end at the shortest meeting time + slack (default 2), potential-based distance shaping;
# same starting values as grid_meet (UNTUNED).
# influence_coef measured here (benchmarks.runners.communication, 1M env steps, success %, seeds 0 / 1 / 2):
# 0.1: 78.0 / 89.0 / 86.0, 1.0: 86.0 / 91.0 / 92.5.
# This entry since 2026-12-18 (benchmarks.runners.communication --methods fdmarl_grounded -params comm_dim:16, as
#   grid_meet_v1-16x16; 1M env steps): 92.5 / 93.0 / 95.5 % (content 55.5 / 57.0 / 58.5 points), independent A2C 72.0 / 82.0 / 78.5.
#   At 500k: 90.5 / 92.5 / 91.5 % (independent A2C 69.5 / 78.0 / 79.0); learning curves (--curve-every 250000, seeds
#   0 / 1): 87 / 91 % at 250k (just above this entry's 200k budget), 90 / 90 at 500k, 87-98 % from 750k to 3M.
# Since 2026-12-18 the decoder also reconstructs the action the message was sent with (message_decoder_target:
#   observation_and_action; heard one step late, the message then says where its sender is now): seeds 0 / 1 / 2 at
#   250k 91.5 / 93.0 / 95.5 % (86.5 / 91.0 / 87.0 without; independent A2C 69.5 / 76.5 / 79.5), at 1M 93.5 / 96.5 /
#   96.5 % (92.5 / 93.0 / 95.5 without; independent A2C 72.0 / 81.0 / 78.0), content values 56-62 points.
# Budget 300k since 2026-12-20 (was 200k): issue 8's targets met there on 9 seeds (README): 93.9 % (content 57.4 points)
#   against independent A2C's 72.1 % (the ia2c entry's budget is the same), go-to-centre 71.1, informed 94.9.
# The paper's method on this id: --algo fdmarl (hyperparams/fdmarl.yml).
grid_meet_v1-8x8:
  n_timesteps: !!float 3e5
  policy: MlpCommPolicy
  n_envs: 16
  n_steps: 8
  learning_rate: !!float 7e-4
  gamma: 0.99
  ent_coef: 0.01
  comm_dim: 16
  comm_coef: 0.0
  message_autoencoder_coef: 1.0
  policy_kwargs:
    net_arch: [64, 64]
    learn_comm_std: false
    comm_log_std_init: -3.0
    message_sees_inbox: false
    message_decoder_target: observation_and_action
  env_kwargs:
    distance_reward: potential

# influence_coef measured here (benchmarks.runners.communication -params influence_coef:X, 1M env steps, success %):
# 0: 42.0 (seed 0), 0.1: 53.0 / 53.0 / 39.0, 1.0: 57.5 / 57.5 / 57.0, 3.0: 61.5 / 52.5, 10: 25.5 (seed 0).
# A fixed message noise (learn_comm_std: false, std 1 = exp(comm_log_std_init 0)) at influence 1.0: 68.0 / 59.5 / 63.0
# (content 60.0 / 48.0 / 57.0 points) against 57.5 / 57.5 / 57.0 with the std trained (it grew to 1.8-2.4 for one agent).
# This entry since 2026-12-18 (benchmarks.runners.communication --methods fdmarl_grounded -params comm_dim:16): the
#   grounded channel of traffic_junction_v1-easy with 16 message dims, 1M env steps: 88.0 / 81.5 / 82.5 / 84.5 / 80.0 %
#   on seeds 0-4 (content 83.0 / 72.5 / 76.0 / 78.5 / 74.0 points), independent A2C 31.5 / 32.5 / 37.5 (seeds 0-2);
#   with 8 dims 58.5 % (seed 0): the code has to
#   hold the whole observation (11 values). The README has every seed.
# The paper's method on this id: --algo fdmarl (hyperparams/fdmarl.yml).
grid_meet_v1-16x16:
  n_timesteps: !!float 1e6
  policy: MlpCommPolicy
  n_envs: 16
  n_steps: 8
  learning_rate: !!float 7e-4
  gamma: 0.99
  ent_coef: 0.01
  comm_dim: 16
  comm_coef: 0.0
  message_autoencoder_coef: 1.0
  policy_kwargs:
    net_arch: [64, 64]
    learn_comm_std: false
    comm_log_std_init: -3.0
    message_sees_inbox: false
  env_kwargs:
    distance_reward: potential

# grid_meet_v1-32x32 since 2026-12-20: the grounded channel of grid_meet_v1-16x16 (benchmarks.runners.communication --tasks
#   grid_meet_v1-32x32 --methods fdmarl_grounded -params comm_dim:16, 2M env steps, seed 0, 200 episodes): 63.5 %
#   success (content value 63.0 points) against 16.0 % with the paper configuration this entry had (content 15.5);
#   informed reference 88.0, go-to-centre 12.0. The paper's method: --algo fdmarl.
grid_meet_v1-32x32:
  n_timesteps: !!float 2e6
  policy: MlpCommPolicy
  n_envs: 16
  n_steps: 8
  learning_rate: !!float 7e-4
  gamma: 0.99
  ent_coef: 0.01
  comm_dim: 16
  comm_coef: 0.0
  message_autoencoder_coef: 1.0
  policy_kwargs:
    net_arch: [64, 64]
    learn_comm_std: false
    comm_log_std_init: -3.0
    message_sees_inbox: false
  env_kwargs:
    distance_reward: potential

# UNTUNED: this id's learner settings with the grounded channel (not measured).
traffic_junction-easy:
  n_timesteps: !!float 2e6
  policy: MlpCommPolicy
  n_envs: 16
  n_steps: 5
  learning_rate: lin_7e-4
  gamma: 0.99
  ent_coef: 0.01
  comm_dim: 16
  comm_coef: 0.0
  message_autoencoder_coef: 1.0
  policy_kwargs:
    net_arch: [64, 64]
    learn_comm_std: false
    comm_log_std_init: -3.0
    message_sees_inbox: false
  arrival_curriculum:
    p_arrive: [0.1, 0.2]
    fraction: [0.125, 0.625]

# UNTUNED: this id's learner settings with the grounded channel (not measured).
traffic_junction-medium:
  n_timesteps: !!float 5e6
  policy: MlpCommPolicy
  n_envs: 16
  n_steps: 8
  learning_rate: lin_7e-4
  gamma: 0.99
  ent_coef: 0.01
  comm_dim: 16
  comm_coef: 0.0
  message_autoencoder_coef: 1.0
  policy_kwargs:
    net_arch: [128, 128]
    learn_comm_std: false
    comm_log_std_init: -3.0
    message_sees_inbox: false
  arrival_curriculum:
    p_arrive: [0.02, 0.05]
    fraction: [0.125, 0.625]

# UNTUNED: this id's learner settings with the grounded channel (not measured).
traffic_junction-hard:
  n_timesteps: !!float 1e7
  policy: MlpCommPolicy
  n_envs: 16
  n_steps: 16
  learning_rate: lin_7e-4
  gamma: 0.99
  ent_coef: 0.01
  comm_dim: 16
  comm_coef: 0.0
  message_autoencoder_coef: 1.0
  policy_kwargs:
    net_arch: [128, 128]
    learn_comm_std: false
    comm_log_std_init: -3.0
    message_sees_inbox: false
  arrival_curriculum:
    p_arrive: [0.03, 0.05]
    fraction: [0.125, 0.625]

# Traffic Junction v1 (IC3Net's arrival rule: a new car enters its entry cell even when occupied); same settings
# as the v0 entries above (UNTUNED).
# Measured with benchmarks.runners.communication's settings (n_steps 10, constant learning rate unless said; evaluated at
# p_arrive 0.2), 2M env steps, success % per seed (content value, points):
#   paper configuration (v1 hard keeps it): 52.0 / 57.0 / - (0.5 / 0); at 5M 66.5 / 62.5 / 56.5 (0 / 1 / 0)
#   fixed std 1 + positive signalling 0.1 + positive listening 0.1: 55.5 / 66.0 / 57.5 (8.0 / 22.0 / 6.0)
#   the same with message_sees_inbox false, net [64, 64] (this entry): 83.0 / 59.0 / 76.0 / 62.0 / 69.0 / 66.0 / 75.0
#   (seeds 0-6; content 45.5 / 8.0 / 30.0 / 19.5 / 15.0 / 15.0 / 28.0), mean 70.0; independent A2C 66.5 / 45.5 / 67.0 /
#   62.0 / 69.0 / 64.0 / 64.5, mean 62.6
#   this entry, seeds 7 / 8: 61.5 / 72.5; nine seeds 69.3 against 65.7 for independent A2C's best (lin_7e-4)
#   the same with learning_rate lin_7e-4: 66.5 / 70.0 / 67.5 / 62.5 / 71.5 / 69.5 / 68.5, mean 68.0 (content 19.2);
#   independent A2C the same way 66.2, its best (the ia2c entry)
#   the same with net [128, 128] and lin_7e-4: 69.0 / 76.0 / 65.0 / 70.5 / 74.0 / 64.5 / 52.5, mean 67.4 (a three-seed
#   screen on seeds 1 / 3 / 4 gave 73.5 and shipped it for a while); independent A2C the same way 64.1
# influence_coef 1.0 (grid_meet's value) gave 57.0 % at 5M with the channel unused, so 0.1 stays.
# This entry since 2026-12-18 (benchmarks.runners.communication --methods fdmarl_grounded): the no-relay message head trained
#   by the message autoencoder alone (comm_coef 0, message_autoencoder_coef 1) with the message std fixed at exp(-3):
#   93.5 / 95.0 / 95.0 / 92.5 / 91.5 % on seeds 0-4 (content 33.5 / 45.5 / 42.0 / 44.0 / 33.5), independent A2C
#   (lin_7e-4) 66.5 / 57.0 / 65.5 / 68.0 / 78.0; the README has every seed.
#   With signalling 0.1 and listening 0.1 as well: 79.0 / 75.0 / 77.5 / 81.0 / 77.0 / 57.0 / 70.5 / 73.0 (seeds 0-7).
#   With 16 message dims (this entry since 2026-12-18, as the grid_meet_v1 entries): 99.0 / 98.0 / 93.5 / 94.0 % on
#   seeds 0-3 (content 48.5 / 47.5 / 40.5 / 44.5) against 93.5 / 95.0 / 95.0 / 92.5 with 8.
# The paper's method on this id: --algo fdmarl (hyperparams/fdmarl.yml).
traffic_junction_v1-easy:
  n_timesteps: !!float 2e6
  policy: MlpCommPolicy
  n_envs: 16
  n_steps: 10
  learning_rate: !!float 7e-4
  gamma: 0.99
  ent_coef: 0.01
  comm_dim: 16
  comm_coef: 0.0
  message_autoencoder_coef: 1.0
  policy_kwargs:
    net_arch: [64, 64]
    learn_comm_std: false
    comm_log_std_init: -3.0
    message_sees_inbox: false
  arrival_curriculum:  # as benchmarks.runners.traffic_junction; the zoo evaluates at the final rate
    p_arrive: [0.1, 0.2]
    fraction: [0.125, 0.625]

# traffic_junction_v1-medium since 2026-12-20: the grounded channel of traffic_junction_v1-easy (its settings, 16 message
#   dims), measured with benchmarks.runners.communication --tasks traffic_junction_v1-medium --methods fdmarl_grounded
#   -params comm_dim:16 (2M env steps, evaluated at p_arrive 0.05, success % seeds 0 / 1): 74.0 / 84.0 (content 3.5 /
#   6.0 points) against the paper configuration's 71.0 / 78.0 (content 0 / 0) and independent A2C's 71.5 / 78.0 with
#   the same settings. The paper's method: --algo fdmarl.
traffic_junction_v1-medium:
  n_timesteps: !!float 5e6
  policy: MlpCommPolicy
  n_envs: 16
  n_steps: 10
  learning_rate: !!float 7e-4
  gamma: 0.99
  ent_coef: 0.01
  comm_dim: 16
  comm_coef: 0.0
  message_autoencoder_coef: 1.0
  policy_kwargs:
    net_arch: [64, 64]
    learn_comm_std: false
    comm_log_std_init: -3.0
    message_sees_inbox: false
  arrival_curriculum:  # as benchmarks.runners.traffic_junction; the zoo evaluates at the final rate
    p_arrive: [0.02, 0.05]
    fraction: [0.125, 0.625]

# traffic_junction_v1-hard since 2026-12-20: the grounded channel with the easy and medium entries' settings. NOT
#   measured on hard (20 car slots; a run of this machine's budgets would end near always-gas for every learner, as
#   medium's did at 2M): chosen because it is the combination measured best on easy and medium. The paper's
#   method: --algo fdmarl.
traffic_junction_v1-hard:
  n_timesteps: !!float 1e7
  policy: MlpCommPolicy
  n_envs: 16
  n_steps: 10
  learning_rate: !!float 7e-4
  gamma: 0.99
  ent_coef: 0.01
  comm_dim: 16
  comm_coef: 0.0
  message_autoencoder_coef: 1.0
  policy_kwargs:
    net_arch: [64, 64]
    learn_comm_std: false
    comm_log_std_init: -3.0
    message_sees_inbox: false
  arrival_curriculum:  # as benchmarks.runners.traffic_junction; the zoo evaluates at the final rate
    p_arrive: [0.03, 0.05]
    fraction: [0.125, 0.625]

# UNTUNED: this id's learner settings with the grounded channel (not measured).
cleanup:
  n_timesteps: !!float 5e7
  policy: MlpCommPolicy
  n_envs: 8
  n_steps: 20
  learning_rate: !!float 1e-4
  gamma: 0.99
  ent_coef: 0.001
  comm_dim: 16
  comm_coef: 0.0
  message_autoencoder_coef: 1.0
  policy_kwargs:
    features_extractor_class: SmallCnnExtractor
    net_arch: []
    learn_comm_std: false
    comm_log_std_init: -3.0
    message_sees_inbox: false

# mpe2 (25-step episodes).
# This entry since 2026-12-18 (benchmarks.runners.communication --tasks simple_speaker_listener_v4 --methods
#   fdmarl_grounded -params comm_dim:16, 1M env steps, team return over 200 episodes): the grounded channel of the
#   traffic_junction_v1-easy and grid_meet_v1 entries, -30.68 / -22.75 on seeds 0 / 1 (content value +10.9 / +13.2),
#   -19.30 on seed 2 (+14.0), mean -24.24; the paper configuration -33.36 / -34.29 (seeds 0 / 1, content -0.2 / -0.3),
#   independent A2C -33.24 / -33.90 / -30.19; no communication (the listener at the landmarks' centroid) -33.21, the
#   speaker naming the goal with mpe2's own say action -15.26 (seed 0's episodes). The README has every seed.
# The paper's method on this id: --algo fdmarl (hyperparams/fdmarl.yml).
simple_speaker_listener_v4:
  n_timesteps: !!float 1e6
  policy: MlpCommPolicy
  n_envs: 16
  n_steps: 5
  learning_rate: !!float 7e-4
  gamma: 0.95
  ent_coef: 0.01
  comm_dim: 16
  comm_coef: 0.0
  message_autoencoder_coef: 1.0
  policy_kwargs:
    net_arch: [64, 64]
    learn_comm_std: false
    comm_log_std_init: -3.0
    message_sees_inbox: false

# simple_reference_v3 (mpe2's 50 actions, say * 5 + move) since 2026-12-20: the grounded channel with a factored action
#   head (policy_kwargs action_factors [10, 5]: one categorical for the say, one for the move) and mpe2's global reward
#   alone (local_ratio 0, as simple_reference_v3-moves; the team return is the same sum). README, "simple_reference_v3".
#   The paper configuration this entry had (comm_dim 8, influence 0.1): 2M env steps, seed 0, return -36.15 (influence
#   1.0: -35.88), content value ~0, independent A2C -36.50. The paper's method: --algo fdmarl.
simple_reference_v3:
  n_timesteps: !!float 2e6
  policy: MlpCommPolicy
  n_envs: 16
  n_steps: 5
  learning_rate: !!float 7e-4
  gamma: 0.95
  ent_coef: 0.01
  comm_dim: 16
  comm_coef: 0.0
  message_autoencoder_coef: 1.0
  policy_kwargs:
    net_arch: [64, 64]
    learn_comm_std: false
    comm_log_std_init: -3.0
    message_sees_inbox: false
    action_factors: [10, 5]
  env_kwargs:
    local_ratio: 0.0

# The same task with five moves per agent instead of 50 (move, say) pairs (sb3_fdmarl.envs.mpe_moves; the env's say
#   channel out of the actions) and mpe2's global reward alone (local_ratio 0: half of what an agent is paid is its
#   own distance to its goal instead of a quarter; the team return is the same sum). This entry since 2026-12-18
#   (benchmarks.runners.communication --tasks simple_reference_v3-moves --methods fdmarl_grounded -params comm_dim:16
#   --env-kwargs local_ratio:0.0, team return over 200 episodes): the grounded channel, 2M env steps -24.55 / -24.28 /
#   -27.77 (seeds 0-2, content value +12.5 / +12.9 / +8.2), 6M -17.25 (seed 0, content +19.1), the
#   goal-told oracle's level (-17.12 on those episodes); independent A2C with mpe2's say channel (simple_reference_v3,
#   local_ratio 0) -35.38 at 6M; the grounded channel with the 50 actions -35.48 at 2M. The README has every run.
# The paper's method on this id: --algo fdmarl (hyperparams/fdmarl.yml).
simple_reference_v3-moves:
  n_timesteps: !!float 2e6
  policy: MlpCommPolicy
  n_envs: 16
  n_steps: 5
  learning_rate: !!float 7e-4
  gamma: 0.95
  ent_coef: 0.01
  comm_dim: 16
  comm_coef: 0.0
  message_autoencoder_coef: 1.0
  policy_kwargs:
    net_arch: [64, 64]
    learn_comm_std: false
    comm_log_std_init: -3.0
    message_sees_inbox: false
  env_kwargs:
    local_ratio: 0.0

# UNTUNED: this id's learner settings with the grounded channel (not measured).
smax-3m:
  n_timesteps: !!float 5e6
  policy: MlpCommPolicy
  n_envs: 128
  n_steps: 16
  learning_rate: lin_0.004
  gamma: 0.99
  gae_lambda: 0.95
  ent_coef: 0.01
  comm_dim: 16
  comm_coef: 0.0
  message_autoencoder_coef: 1.0
  policy_kwargs:
    net_arch: [64, 64]
    learn_comm_std: false
    comm_log_std_init: -3.0
    message_sees_inbox: false
  env_kwargs:
    timeout_terminates: true

# UNTUNED: this id's learner settings with the grounded channel (not measured).
smax-2s3z:
  n_timesteps: !!float 1e7
  policy: MlpCommPolicy
  n_envs: 128
  n_steps: 64
  learning_rate: lin_0.004
  gamma: 0.99
  gae_lambda: 0.95
  ent_coef: 0.001
  comm_dim: 16
  comm_coef: 0.0
  message_autoencoder_coef: 1.0
  policy_kwargs:
    net_arch: [64, 64]
    learn_comm_std: false
    comm_log_std_init: -3.0
    message_sees_inbox: false
  env_kwargs:
    timeout_terminates: true

# UNTUNED: this id's learner settings with the grounded channel (not measured).
smax-5m_vs_6m:
  n_timesteps: !!float 5e6
  policy: MlpCommPolicy
  n_envs: 256
  n_steps: 16
  learning_rate: lin_0.004
  gamma: 0.99
  gae_lambda: 0.95
  ent_coef: 0.001
  comm_dim: 16
  comm_coef: 0.0
  message_autoencoder_coef: 1.0
  policy_kwargs:
    net_arch: [64, 64]
    learn_comm_std: false
    comm_log_std_init: -3.0
    message_sees_inbox: false
  env_kwargs:
    timeout_terminates: true

# UNTUNED: this id's learner settings with the grounded channel (not measured).
smax-3s5z_vs_3s6z:
  n_timesteps: !!float 4e6
  policy: MlpCommPolicy
  n_envs: 256
  n_steps: 16
  learning_rate: lin_0.004
  gamma: 0.99
  gae_lambda: 0.95
  ent_coef: 0.001
  comm_dim: 16
  comm_coef: 0.0
  message_autoencoder_coef: 1.0
  policy_kwargs:
    net_arch: [64, 64]
    learn_comm_std: false
    comm_log_std_init: -3.0
    message_sees_inbox: false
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
  comm_dim: 16
  comm_coef: 0.0
  message_autoencoder_coef: 1.0
  policy_kwargs:
    net_arch: [64, 64]
    learn_comm_std: false
    comm_log_std_init: -3.0
    message_sees_inbox: false
    message_decoder_target: observation_and_action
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
  comm_dim: 16
  comm_coef: 0.0
  message_autoencoder_coef: 1.0
  policy_kwargs:
    net_arch: [64, 64]
    learn_comm_std: false
    comm_log_std_init: -3.0
    message_sees_inbox: false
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
  comm_dim: 16
  comm_coef: 0.0
  message_autoencoder_coef: 1.0
  policy_kwargs:
    net_arch: [64, 64]
    learn_comm_std: false
    comm_log_std_init: -3.0
    message_sees_inbox: false
  env_kwargs:
    distance_reward: false
