# A trial for the task suite (benchmarks/task_suite.py --pip-conf): PIP's defaults plus the policy prior
# (policy_prior=True), an actor that learns to make the plans the planner scores best and whose plan every search
# tries. The tasks are those with the largest action spaces (6-D: a 5-step plan is a 30-D search for the swarm), and
# one with 2-D actions. The results are in docs/task_suite.md.

DMCWalkerWalk-v0:
  n_timesteps: 50000
  policy: MlpPolicy
  policy_prior: True

DMCCheetahRun-v0:
  n_timesteps: 50000
  policy: MlpPolicy
  policy_prior: True

DMCHopperStand-v0:
  n_timesteps: 50000
  policy: MlpPolicy
  policy_prior: True

DMCReacherHard-v0:
  n_timesteps: 50000
  policy: MlpPolicy
  policy_prior: True
