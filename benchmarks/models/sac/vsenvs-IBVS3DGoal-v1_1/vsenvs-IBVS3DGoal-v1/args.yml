algo: sac
device: cpu
env: vsenvs/IBVS3DGoal-v1
env_kwargs: null
eval_env_kwargs:
  robot: ideal
  sensor: points
gym_packages:
- vsenvs
n_timesteps: 150000
seed: 0
