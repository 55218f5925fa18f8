# A trial for the task suite (benchmarks/task_suite.py --pip-conf): PIP's defaults with a target network on DeepMind
# Control's cartpole-swingup_sparse. With its defaults (tau=1: the critic bootstraps from itself) the evaluation
# returns of seed 0 jumped between 0 and 478 from one evaluation to the next; a slowly moving target copy of the
# critic (Polyak averaging, tau=0.005 per gradient step, as SB3's SAC and TD3) steadies the TD targets. The results
# are in docs/task_suite.md.

DMCCartpoleSwingupSparse-v0:
  n_timesteps: 100000
  policy: MlpPolicy
  tau: 0.005
