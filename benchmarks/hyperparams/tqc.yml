# TQC (sb3-contrib) for the vsenvs IDs (rl-baselines3-zoo format; `python -m benchmarks train --algo tqc`).
# The goal variants (vsenvs/*Goal-v1, vsenvs/goal.py) train with HER: their reward is
# compute_reward of the goals, so they take no FailurePenalty; the 3-D IBVS goal variant trains
# without the visibility check instead (nothing ends its episodes early but success).
# Training conditions as in ppo.yml; evaluation uses the registered defaults.

vsenvs/CableRobot-v1:
  n_timesteps: !!float 5e4
  policy: 'vsenvs.agents.ScaledTQCPolicy'
  env_kwargs:
    sensor: 'position'
    p_start: 'random'
    max_episode_steps: 200
  env_wrapper:
    - vsenvs.agents.FailurePenalty:
        penalty: 30.0
  monitor_kwargs: "dict(info_keywords=('is_success',))"
  buffer_size: 100000
  learning_starts: 1000
  batch_size: 256
  gamma: 0.98
  tau: 0.02
  learning_rate: !!float 7.3e-4
  ent_coef: 'auto'
  train_freq: 1
  gradient_steps: 1
  policy_kwargs: "dict(observation_scale=10.0, net_arch=[64, 64], n_critics=2)"

vsenvs/IBVS3D-v1:
  n_timesteps: !!float 5e4
  policy: 'vsenvs.agents.ScaledTQCPolicy'
  env_kwargs:
    robot: 'ideal'
    sensor: 'points'
    max_episode_steps: 100
  env_wrapper:
    - vsenvs.agents.FailurePenalty:
        penalty: 5.0
  monitor_kwargs: "dict(info_keywords=('is_success',))"
  buffer_size: 100000
  learning_starts: 1000
  batch_size: 256
  gamma: 0.95
  tau: 0.02
  learning_rate: !!float 7.3e-4
  ent_coef: 'auto'
  train_freq: 1
  gradient_steps: 1
  policy_kwargs: "dict(observation_scale=10.0, net_arch=[128, 128], n_critics=2)"

vsenvs/IBVS3DGoal-v1:
  n_timesteps: !!float 5e4
  policy: 'vsenvs.agents.ScaledTQCPolicy'
  env_kwargs:
    robot: 'ideal'
    sensor: 'points'
    check_visibility: False
    max_episode_steps: 100
  monitor_kwargs: "dict(info_keywords=('is_success',))"
  replay_buffer_class: HerReplayBuffer
  replay_buffer_kwargs: "dict(goal_selection_strategy='future', n_sampled_goal=4)"
  buffer_size: 100000
  learning_starts: 1000
  batch_size: 256
  gamma: 0.95
  tau: 0.02
  learning_rate: !!float 7.3e-4
  ent_coef: 'auto'
  train_freq: 1
  gradient_steps: 1
  policy_kwargs: "dict(observation_scale=10.0, net_arch=[128, 128], n_critics=2)"

vsenvs/PBVSArm-v1:
  n_timesteps: !!float 5e4
  policy: 'vsenvs.agents.ScaledTQCPolicy'
  env_kwargs:
    sensor: 'keypoints'
    max_episode_steps: 300
  env_wrapper:
    - vsenvs.agents.FailurePenalty:
        penalty: 50.0
  monitor_kwargs: "dict(info_keywords=('is_success',))"
  buffer_size: 100000
  learning_starts: 1000
  batch_size: 256
  gamma: 0.98
  tau: 0.02
  learning_rate: !!float 7.3e-4
  ent_coef: 'auto'
  train_freq: 1
  gradient_steps: 1
  policy_kwargs: "dict(observation_scale=10.0, net_arch=[64, 64], n_critics=2)"

vsenvs/PBVSArmGoal-v1:
  n_timesteps: !!float 5e4
  policy: 'vsenvs.agents.ScaledTQCPolicy'
  env_kwargs:
    sensor: 'keypoints'
    max_lost_frames: 1000000
    max_episode_steps: 300
  monitor_kwargs: "dict(info_keywords=('is_success',))"
  replay_buffer_class: HerReplayBuffer
  replay_buffer_kwargs: "dict(goal_selection_strategy='future', n_sampled_goal=4)"
  buffer_size: 100000
  learning_starts: 1000
  batch_size: 256
  gamma: 0.98
  tau: 0.02
  learning_rate: !!float 7.3e-4
  ent_coef: 'auto'
  train_freq: 1
  gradient_steps: 1
  policy_kwargs: "dict(observation_scale=10.0, net_arch=[64, 64], n_critics=2)"
