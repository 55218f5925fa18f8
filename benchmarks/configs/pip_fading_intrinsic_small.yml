# A trial for the task suite (benchmarks/task_suite.py --pip-conf): PIP's defaults plus an intrinsic reward of 0.1 (the
# novelty of each next state, random network distillation) that fades once the reward is found: it keeps its weight
# until the critic first learns from a positive reward, then halves every 2,000 critic minibatches (about 2,000
# agent steps). The same tasks as pip_fading_intrinsic.yml's first six, with a tenth of its weight; run so far on
# hopper-stand to the end (MountainCarContinuous-v0 was stopped at 8,000 steps). The results are in docs/task_suite.md.

MountainCarContinuous-v0:
  n_timesteps: 20000
  policy: MlpPolicy
  intrinsic_reward: 0.1
  intrinsic_reward_kwargs:
    fade_half_life: 2000

DMCHopperStand-v0:
  n_timesteps: 50000  # agent steps: 100,000 simulator steps at action repeat 2
  policy: MlpPolicy
  intrinsic_reward: 0.1
  intrinsic_reward_kwargs:
    fade_half_life: 2000

DMCFingerTurnHard-v0:
  n_timesteps: 50000
  policy: MlpPolicy
  intrinsic_reward: 0.1
  intrinsic_reward_kwargs:
    fade_half_life: 2000

DMCCartpoleSwingupSparse-v0:
  n_timesteps: 100000
  policy: MlpPolicy
  intrinsic_reward: 0.1
  intrinsic_reward_kwargs:
    fade_half_life: 2000

DMCPendulumSwingup-v0:
  n_timesteps: 100000
  policy: MlpPolicy
  intrinsic_reward: 0.1
  intrinsic_reward_kwargs:
    fade_half_life: 2000

DMCWalkerWalk-v0:
  n_timesteps: 50000
  policy: MlpPolicy
  intrinsic_reward: 0.1
  intrinsic_reward_kwargs:
    fade_half_life: 2000
