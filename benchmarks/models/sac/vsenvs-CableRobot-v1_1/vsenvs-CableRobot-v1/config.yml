batch_size: 256
buffer_size: 150000
ent_coef: auto
env_kwargs:
  max_episode_steps: 200
  p_start: random
  sensor: position
env_wrapper:
- vsenvs.agents.FailurePenalty:
    penalty: 30.0
- vsenvs.agents.SuccessBonus:
    bonus: 5.0
gamma: 0.98
gradient_steps: 1
learning_rate: 0.00073
learning_starts: 1000
monitor_kwargs: dict(info_keywords=('is_success',))
n_timesteps: 150000.0
policy: vsenvs.agents.ScaledSACPolicy
policy_kwargs: dict(observation_scale=10.0, log_std_init=-3, net_arch=[64, 64])
tau: 0.02
train_freq: 1
use_sde: true
