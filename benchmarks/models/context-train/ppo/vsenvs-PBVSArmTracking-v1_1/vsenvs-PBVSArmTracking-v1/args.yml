algo: ppo
device: cpu
env: vsenvs/PBVSArmTracking-v1
env_kwargs: null
eval_env_kwargs:
  context: test
  displace_on_success: false
  sensor: keypoints
gym_packages:
- vsenvs
n_timesteps: 301056
seed: 0
