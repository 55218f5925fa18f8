# A trial for the task suite (benchmarks/task_suite.py --pip-conf): PIP's defaults plus the policy prior with 16
# proposals a search (the prior's plan and 15 Gaussian draws around it, standard deviation 0.3 of the action range's
# half-width), in place of 16 of the swarm's 50 random particles, as TD-MPC2's planner draws part of its population
# from its policy. The results are in docs/task_suite.md.

DMCWalkerWalk-v0:
  n_timesteps: 50000
  policy: MlpPolicy
  policy_prior: True
  policy_prior_kwargs:
    n_proposals: 16
    proposal_noise: 0.3

DMCCheetahRun-v0:
  n_timesteps: 50000
  policy: MlpPolicy
  policy_prior: True
  policy_prior_kwargs:
    n_proposals: 16
    proposal_noise: 0.3

DMCPendulumSwingup-v0:
  n_timesteps: 100000  # agent steps: 200,000 simulator steps at action repeat 2
  policy: MlpPolicy
  policy_prior: True
  policy_prior_kwargs:
    n_proposals: 16
    proposal_noise: 0.3
