# A trial for the task suite (benchmarks/task_suite.py --pip-conf): PIP's defaults plus a learned reward model on
# DeepMind Control's cartpole-swingup_sparse. The task pays 1 a step only inside a narrow region (pole within about
# 6 degrees of upright, cart near the centre) and 0 elsewhere: a sharp edge that the critic's smooth values blur, so
# plans scored by the sum of values can drift out of the region. With reward_model=True plans are scored by the
# predicted rewards of their steps plus the value at their end. The results are in docs/task_suite.md.

DMCCartpoleSwingupSparse-v0:
  n_timesteps: 100000
  policy: MlpPolicy
  reward_model: true
