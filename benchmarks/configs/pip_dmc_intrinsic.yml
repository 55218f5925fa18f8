# A trial for the task suite (benchmarks/task_suite.py --pip-conf): PIP's defaults plus the intrinsic reward that
# zoo_configs/pip.yml gives MountainCarContinuous-v0, on the two DeepMind Control tasks, where PIP's defaults missed
# their targets. With intrinsic_reward the critic also learns the novelty of each next state (random network
# distillation), so plans that reach states not seen before score higher until the sparse reward is found.
# The results are in docs/task_suite.md.

DMCCartpoleSwingupSparse-v0:
  n_timesteps: 100000
  policy: MlpPolicy
  intrinsic_reward: 1.0

DMCPendulumSwingup-v0:
  n_timesteps: 100000
  policy: MlpPolicy
  intrinsic_reward: 1.0
