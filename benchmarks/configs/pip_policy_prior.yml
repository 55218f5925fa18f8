# A trial for the task suite (benchmarks/task_suite.py --pip-conf): PIP's defaults plus the policy prior
# (policy_prior=True), an actor that learns to make the plans the planner scores best and whose plan every search
# tries, on walker-walk, whose 6-D actions make a 5-step plan a 30-D search for the swarm. The results are in
# docs/task_suite.md.

DMCWalkerWalk-v0:
  n_timesteps: 50000
  policy: MlpPolicy
  policy_prior: True
