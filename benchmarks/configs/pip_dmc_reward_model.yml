# A trial for the task suite (benchmarks/task_suite.py --pip-conf): PIP's defaults plus a learned reward model on
# DeepMind Control tasks beyond the two swing-ups. With reward_model=True plans are scored by the predicted rewards of
# their steps plus the value at their end (as TD-MPC2 and LOOP score them) instead of the sum of the critic's values
# along the plan (the paper's score, PIP's default). The results are in docs/task_suite.md.

DMCWalkerWalk-v0:
  n_timesteps: 50000  # agent steps: 100,000 simulator steps at action repeat 2
  policy: MlpPolicy
  reward_model: true

DMCFingerTurnHard-v0:
  n_timesteps: 50000
  policy: MlpPolicy
  reward_model: true

DMCCheetahRun-v0:
  n_timesteps: 50000
  policy: MlpPolicy
  reward_model: true

DMCHopperStand-v0:
  n_timesteps: 50000
  policy: MlpPolicy
  reward_model: true
