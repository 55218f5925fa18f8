# PIP (Planning-Integrated Policy) on the paper's two sparse-reward environments, with sb3-pip's settings, chosen with
# benchmarks/sample_efficiency.py (the measurements are in docs/results.md). Every other environment gets the
# library's defaults (the `default` section): the task suite runs them on every other task, one configuration, and
# the per-task settings it once had here (MountainCarContinuous-v0 and two DeepMind Control tasks) are the trial
# file benchmarks/configs/pip_per_task.yml, with what they measured in docs/task_suite.md.
# The paper's Table I is `pip_paper.yml`.
# Used by `sb3-pip train --algo pip` unless -conf/--conf-file is given; override single values with
# `--hyperparams key:value` (rl-zoo replaces a whole `policy_kwargs`, so repeat all of it when changing it).
# `policy_kwargs` is a Python expression; `sb3-pip train` evaluates it with sb3-pip's names (RBFFeaturesExtractor,
# the planners, LinearSchedule for planner schedules ...: sb3_pip.zoo.ZOO_NAMES) beside rl-zoo's (nn, th, np ...).
# What differs from Table I says so; everything else is the paper's value.

ContinuousGridWorld-v0:
  n_timesteps: 6000  # 400 episodes x 15 steps (Table I: 2e4 episodes)
  policy: MlpPolicy
  # Table I: critic 64-64-32 over 10x10 RBF units. Planner: PIP's default PSO (c1 = c2 = 1.4, w = 0.7, plan length 5)
  # with 5 iterations, where Table I has c1 = c2 = 0.5, w = 0.3, 3 iterations and plan length 10: even with the true
  # model and the true value function, Table I's planner falls well short of the best return, PIP's default PSO
  # comes close to it, and more iterations bring it closer (benchmarks/planner_quality.py; docs/results.md).
  policy_kwargs: "dict(net_arch=[64, 64, 32], activation_fn=nn.ReLU, features_extractor_class=RBFFeaturesExtractor,
    features_extractor_kwargs=dict(n_centers=(10, 10)), planner_class='pso', planner_kwargs=dict(n_particles=50,
    n_iterations=5, c1=1.4, c2=1.4, w=0.7, n_neighbors=20, plan_length=5))"
  learning_rate: 0.001
  buffer_size: 150000
  batch_size: 256
  gamma: 0.95
  train_freq: [1, "episode"]
  gradient_steps: -1  # one critic update per environment step, made at the episode's end (Table I: one per episode)
  tau: 1.0
  # a learned reward model r_hat(s, a, s'): plans are scored sum gamma^n r_hat + gamma^N V (Table I: sum of V). The
  # goal's sharp edge is what the smooth RBF critic misses; the reward model sees it.
  reward_model: true
  dynamics_model: learned
  learning_starts: 300  # random steps (20 episodes) the world model is fitted on
  dynamics_kwargs: {train_freq: 0}  # the world model stays as first fitted (PIP's default keeps it learning online)

SparsePendulum-v0:
  n_timesteps: 20000  # 200 episodes x 100 steps (Table I: 2e4 episodes)
  policy: MlpPolicy
  # critic 256-256 (Table I: 1024-512-256, several times the cost of each plan evaluation; docs/results.md)
  # over Table I's 5x5x17 RBF units and Table I's PSO
  policy_kwargs: "dict(net_arch=[256, 256], activation_fn=nn.ReLU, features_extractor_class=RBFFeaturesExtractor,
    features_extractor_kwargs=dict(n_centers=(5, 5, 17)), planner_class='pso', planner_kwargs=dict(n_particles=50,
    n_iterations=3, c1=1.4, c2=1.4, w=0.7, n_neighbors=20, plan_length=5))"
  learning_rate: 0.001
  buffer_size: 1000000
  batch_size: 256
  gamma: 0.95
  train_freq: [1, "episode"]
  gradient_steps: -1  # one critic update per environment step, made at the episode's end (Table I: one per episode)
  tau: 1.0
  dynamics_model: learned
  learning_starts: 1000  # random steps (10 episodes) the world model is fitted on
  # the world model keeps learning from the replay buffer, once per episode (up to 100 gradient steps, early stopping
  # on a held-out split); Table I freezes it after pretraining. Random exploration rarely brings the pendulum up, so a
  # frozen model is poor exactly where the swing-up must balance (docs/results.md)
  dynamics_kwargs: {train_freq: 100, gradient_steps: 100}

# Every other environment: the library's defaults, for the budget of learn() without an argument (rl-zoo reads this
# section for an id the file has no section for; -n sets another budget)
default:
  n_timesteps: 10000
  policy: MlpPolicy
