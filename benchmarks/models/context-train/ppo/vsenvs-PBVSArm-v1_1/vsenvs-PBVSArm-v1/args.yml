algo: ppo
device: cpu
env: vsenvs/PBVSArm-v1
env_kwargs: null
eval_env_kwargs:
  context: test
  sensor: keypoints
gym_packages:
- vsenvs
n_timesteps: 151552
seed: 0
