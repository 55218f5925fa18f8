# A trial for the task suite (benchmarks/task_suite.py --pip-conf): PIP's defaults plus an intrinsic reward of a tenth
# of MountainCarContinuous-v0's, on DeepMind Control's pendulum-swingup. There PIP failed to swing up from a few start
# states near the bottom, in training as in evaluation, so its replay buffer holds few swing-ups from there; the
# novelty bonus (random network distillation) rewards plans that reach states not seen before, and at 0.1 it stays
# below the task's reward of up to 1 a step (at 1.0 it drowned cartpole-swingup_sparse's). The results are in
# docs/task_suite.md.

DMCPendulumSwingup-v0:
  n_timesteps: 100000
  policy: MlpPolicy
  intrinsic_reward: 0.1
