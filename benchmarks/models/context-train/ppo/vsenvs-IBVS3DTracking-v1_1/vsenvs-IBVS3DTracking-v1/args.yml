algo: ppo
device: cpu
env: vsenvs/IBVS3DTracking-v1
env_kwargs: null
eval_env_kwargs:
  context: test
  robot: ideal
  sensor: points
gym_packages:
- vsenvs
n_timesteps: 1001472
seed: 0
