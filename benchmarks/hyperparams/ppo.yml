# PPO for the vsenvs IDs (rl-baselines3-zoo format; `python -m benchmarks train --algo ppo`).
# env_kwargs are the training conditions: the fast sensors, a shorter time limit and, through
# FailurePenalty, a cost on ending an episode by failure (leaving the region, losing the target,
# a joint limit) so that crashing out never beats servoing; on the 3-D IBVS tasks, SuccessBonus,
# so that the 2 mm tolerance itself is worth reaching. No VecNormalize of observations:
# the Scaled*Policy classes (vsenvs/agents.py) scale them inside the policy, so the shipped
# zip is the whole policy. Evaluation uses the registered defaults (train.py's EVAL_KWARGS).

vsenvs/CableRobot-v1: &cable
  n_timesteps: !!float 2e5
  policy: 'vsenvs.agents.ScaledPPOPolicy'
  env_kwargs:
    sensor: 'position'
    p_start: 'random'
    max_episode_steps: 200
  env_wrapper:
    - vsenvs.agents.FailurePenalty:
        penalty: 30.0
  monitor_kwargs: "dict(info_keywords=('is_success',))"
  normalize: "dict(norm_obs=False, norm_reward=True)"
  n_envs: 4
  n_steps: 512
  batch_size: 128
  n_epochs: 10
  gamma: 0.98
  gae_lambda: 0.95
  learning_rate: !!float 3e-4
  ent_coef: 0.0
  clip_range: 0.2
  policy_kwargs: "dict(observation_scale=10.0, log_std_init=-2.0, net_arch=dict(pi=[64, 64], vf=[64, 64]))"

vsenvs/IBVS3D-v1: &ibvs3d
  n_timesteps: !!float 1e6
  policy: 'vsenvs.agents.ScaledPPOPolicy'
  env_kwargs:
    robot: 'ideal'
    sensor: 'points'
    max_episode_steps: 100
  env_wrapper:
    - vsenvs.agents.FailurePenalty:
        penalty: 5.0
    - vsenvs.agents.SuccessBonus:
        bonus: 1.0
  monitor_kwargs: "dict(info_keywords=('is_success',))"
  normalize: "dict(norm_obs=False, norm_reward=True)"
  n_envs: 4
  n_steps: 512
  batch_size: 128
  n_epochs: 10
  gamma: 0.98
  gae_lambda: 0.95
  learning_rate: lin_3e-4  # decays to 0: at a constant rate the eval success swung 0-90 %
  ent_coef: 0.0
  clip_range: 0.2
  policy_kwargs: "dict(observation_scale=10.0, log_std_init=-1.0, net_arch=dict(pi=[128, 128], vf=[128, 128]))"

vsenvs/PBVSArm-v1: &pbvs
  n_timesteps: !!float 1.5e5
  policy: 'vsenvs.agents.ScaledPPOPolicy'
  env_kwargs:
    sensor: 'keypoints'
    max_episode_steps: 300
  env_wrapper:
    - vsenvs.agents.FailurePenalty:
        penalty: 50.0
  monitor_kwargs: "dict(info_keywords=('is_success',))"
  normalize: "dict(norm_obs=False, norm_reward=True)"
  n_envs: 4
  n_steps: 512
  batch_size: 128
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  learning_rate: !!float 3e-4
  ent_coef: 0.0
  clip_range: 0.2
  policy_kwargs: "dict(observation_scale=10.0, log_std_init=-2.0, net_arch=dict(pi=[64, 64], vf=[64, 64]))"

# The tracking variants: the regulation entries, with the moving target of each paper's
# tracking experiment (PBVS: a new board displacement whenever the tolerance is met; the cable
# robot: the reference on its circle, from random starts so that acquiring it is learnt too).
vsenvs/PBVSArmTracking-v1:
  <<: *pbvs
  n_timesteps: !!float 3e5
  env_kwargs:
    sensor: 'keypoints'
    max_episode_steps: 400

vsenvs/IBVS3DTracking-v1:
  <<: *ibvs3d
  n_timesteps: !!float 4e5
  env_kwargs:
    robot: 'ideal'
    sensor: 'points'

vsenvs/CableRobotTracking-v1:
  <<: *cable
  env_kwargs:
    sensor: 'position'
    p_start: 'random'
    max_episode_steps: 300
