algo: sac
device: cpu
env: vsenvs/CableRobot-v1
env_kwargs: null
eval_env_kwargs:
  sensor: position
gym_packages:
- vsenvs
n_timesteps: 150000
seed: 0
