# A trial for the task suite (benchmarks/task_suite.py --pip-conf): PIP's defaults with 3-step returns for the critic
# on DeepMind Control's cartpole-swingup_sparse. The reward (1 a step, upright and centred only) lies tens of steps of
# swinging away from the start; with one-step returns it moves back one step per bootstrap, and 3-step returns move it
# three times as fast. The results are in docs/task_suite.md.

DMCCartpoleSwingupSparse-v0:
  n_timesteps: 100000
  policy: MlpPolicy
  n_steps: 3
