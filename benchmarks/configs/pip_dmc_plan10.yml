# A trial for the task suite (benchmarks/task_suite.py --pip-conf): PIP's defaults with plans of 10 steps instead of
# 5, on DeepMind Control's pendulum-swingup. With its defaults PIP failed there from the same few start states at
# every evaluation (a return of 0: the pendulum never came up), where a longer plan sees further along the swings
# that pump it up. The results are in docs/task_suite.md.

DMCPendulumSwingup-v0:
  n_timesteps: 100000
  policy: MlpPolicy
  policy_kwargs: "dict(planner_kwargs=dict(plan_length=10))"
