batch_size: 128
clip_range: 0.2
ent_coef: 0.0
env_kwargs:
  context: train
  robot: ideal
  sensor: points
env_wrapper:
- vsenvs.agents.FailurePenalty:
    penalty: 5.0
- vsenvs.agents.SuccessBonus:
    bonus: 1.0
gae_lambda: 0.95
gamma: 0.98
learning_rate: lin_3e-4
monitor_kwargs: dict(info_keywords=('is_success',))
n_envs: 4
n_epochs: 10
n_steps: 512
n_timesteps: 400000.0
policy: vsenvs.agents.ScaledPPOPolicy
policy_kwargs: dict(observation_scale=10.0, log_std_init=-1.0, net_arch=dict(pi=[128,
  128], vf=[128, 128]))
