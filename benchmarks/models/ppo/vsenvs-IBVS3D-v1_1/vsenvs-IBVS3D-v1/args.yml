algo: ppo
device: cpu
env: vsenvs/IBVS3D-v1
env_kwargs: null
eval_env_kwargs:
  robot: ideal
  sensor: points
gym_packages:
- vsenvs
n_timesteps: 1000000
seed: 0
