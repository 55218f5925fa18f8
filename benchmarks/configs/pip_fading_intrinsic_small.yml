# A trial for the task suite (benchmarks/task_suite.py --pip-conf): PIP's defaults plus an intrinsic reward of 0.1 (the
# novelty of each next state, random network distillation) that fades once the reward is found: it keeps its weight
# until the critic first learns from a positive reward, then halves every 2,000 critic minibatches (about 2,000
# agent steps). Tried where the defaults never find the reward (MountainCarContinuous-v0, hopper-stand), where a
# lasting intrinsic reward of 1 made things worse (cartpole-swingup_sparse), where a lasting 0.1 helped
# (pendulum-swingup), and on finger-turn_hard and walker-walk. The results are in docs/task_suite.md.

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
