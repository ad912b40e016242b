algo: ppo
device: cpu
env: vsenvs/PBVSArm-v1
env_kwargs: null
eval_env_kwargs:
  sensor: keypoints
gym_packages:
- vsenvs
n_timesteps: 150000
seed: 0
