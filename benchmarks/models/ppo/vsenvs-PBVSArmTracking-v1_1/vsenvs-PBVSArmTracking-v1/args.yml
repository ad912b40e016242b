algo: ppo
device: cpu
env: vsenvs/PBVSArmTracking-v1
env_kwargs: null
eval_env_kwargs:
  displace_on_success: false
  sensor: keypoints
gym_packages:
- vsenvs
n_timesteps: 300000
seed: 0
