# A trial for the task suite (benchmarks/task_suite.py --pip-conf): PIP's defaults with a longer discount horizon and
# a target network on DeepMind Control's cartpole-swingup_sparse. The reward (1 a step, upright and centred only) is
# tens of steps of swinging away from the start; with gamma=0.95 (a horizon of about 20 decisions) the critic's
# value of the swings that lead there is small beside its noise. gamma=0.99 (SB3's SAC default) sees five times
# further, and a target network (tau=0.005) keeps the longer bootstrap stable. The results are in docs/task_suite.md.

DMCCartpoleSwingupSparse-v0:
  n_timesteps: 100000
  policy: MlpPolicy
  gamma: 0.99
  tau: 0.005
