# A trial for the task suite (benchmarks/task_suite.py --pip-conf): PIP's defaults plus an intrinsic reward of 0.1 on
# DeepMind Control's cartpole-swingup_sparse, the weight that helped pendulum-swingup
# (benchmarks/configs/pip_dmc_intrinsic_small.yml). At 1.0 (benchmarks/configs/pip_dmc_intrinsic.yml) the novelty
# bonus, as large as the task's reward of at most 1 a step, drowned it. The results are in docs/task_suite.md.

DMCCartpoleSwingupSparse-v0:
  n_timesteps: 100000
  policy: MlpPolicy
  intrinsic_reward: 0.1
