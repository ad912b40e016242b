batch_size: 256
buffer_size: 100000
ent_coef: auto
env_kwargs:
  check_visibility: false
  max_episode_steps: 100
  robot: ideal
  sensor: points
env_wrapper: null
gamma: 0.95
gradient_steps: 1
learning_rate: 0.00073
learning_starts: 1000
monitor_kwargs: dict(info_keywords=('is_success',))
n_timesteps: 100000.0
policy: vsenvs.agents.ScaledSACPolicy
policy_kwargs: dict(observation_scale=10.0, log_std_init=-3, net_arch=[128, 128])
replay_buffer_class: HerReplayBuffer
replay_buffer_kwargs: dict(goal_selection_strategy='future', n_sampled_goal=4)
tau: 0.02
train_freq: 1
use_sde: true
