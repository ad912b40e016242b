algo: ppo
device: cpu
env: vsenvs/CableRobotTracking-v1
env_kwargs: null
eval_env_kwargs:
  context: test
  sensor: position
gym_packages:
- vsenvs
n_timesteps: 200704
seed: 0
