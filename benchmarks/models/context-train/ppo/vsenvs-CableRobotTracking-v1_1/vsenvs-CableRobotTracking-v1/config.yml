batch_size: 128
clip_range: 0.2
ent_coef: 0.0
env_kwargs:
  context: train
  max_episode_steps: 300
  p_start: random
  sensor: position
env_wrapper:
- vsenvs.agents.FailurePenalty:
    penalty: 30.0
gae_lambda: 0.95
gamma: 0.98
learning_rate: 0.0003
monitor_kwargs: dict(info_keywords=('is_success',))
n_envs: 4
n_epochs: 10
n_steps: 512
n_timesteps: 200000.0
policy: vsenvs.agents.ScaledPPOPolicy
policy_kwargs: dict(observation_scale=10.0, log_std_init=-2.0, net_arch=dict(pi=[64,
  64], vf=[64, 64]))
