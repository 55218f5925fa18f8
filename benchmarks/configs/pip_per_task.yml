# A trial for the task suite (benchmarks/task_suite.py --pip-conf): the per-task settings that zoo_configs/pip.yml
# held for three tasks until 2026-12-21, when the suite went to one configuration (the library's defaults on every
# task but the paper's two). Each was chosen on that task alone; docs/task_suite.md has what each measured beside the
# defaults, and the runs made with them are in docs/data/task_suite/trials/per_task/. Also usable with
# `sb3-pip train --algo pip --env <id> -conf benchmarks/configs/pip_per_task.yml`.

MountainCarContinuous-v0:
  n_timesteps: 20000
  policy: MlpPolicy
  # the defaults plus an intrinsic reward (random network distillation): the flag (+100) lies far beyond where random
  # actions take the car; until it is found the critic knows only the action cost, so plans that hold the car still
  # score best. With the novelty of each next state in the critic's reward, plans that swing the car further than
  # before score higher (benchmarks/exploration.py; docs/results.md)
  intrinsic_reward: 1.0

DMCPendulumSwingup-v0:
  n_timesteps: 100000  # agent steps: 200,000 simulator steps at action repeat 2
  policy: MlpPolicy
  # the defaults plus a small intrinsic reward, a tenth of MountainCar's: from starts at rest near the bottom on one
  # side the swing-up needs several pumping swings, further ahead than a 5-step plan sees, and the novelty bonus
  # raises the value of states not seen before, so plans swing further
  intrinsic_reward: 0.1

DMCCartpoleSwingupSparse-v0:
  n_timesteps: 100000  # agent steps: 200,000 simulator steps at action repeat 2
  policy: MlpPolicy
  # the defaults with 3-step returns for the critic: the task pays only with the pole upright and the cart centred,
  # tens of steps of swinging away from the start; 3-step returns move that reward back three steps per bootstrap
  n_steps: 3
