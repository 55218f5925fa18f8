# PIP (Planning-Integrated Policy) with the paper's settings: Table I of Wulur et al. (IJCNN 2021), per environment.
# `sb3-pip reproduce` trains PIP with it; for `sb3-pip train` pass `-conf` with the path that
# `python -c "from sb3_pip.zoo import config_path; print(config_path('pip_paper'))"` prints. Override single values with
# `--hyperparams key:value` (rl-zoo replaces a whole `policy_kwargs`, so repeat all of it when changing it).
# `policy_kwargs` is a Python expression; `sb3-pip train` evaluates it with sb3-pip's names (RBFFeaturesExtractor,
# the planners, LinearSchedule for planner schedules ...: sb3_pip.zoo.ZOO_NAMES) beside rl-zoo's (nn, th, np ...).
# Values Table I does not give are marked `not in Table I`. `pip.yml` holds sb3-pip's own settings instead.

ContinuousGridWorld-v0:
  n_timesteps: 300000  # Table I: 2e4 episodes x 15 max steps
  policy: MlpPolicy
  # Table I: critic 64-64-32, relu, over 10x10 radial basis units; PSO 50 particles, 3 iterations, c1 = c2 = 0.5,
  # w = 0.3, neighbourhood 20, plan length 10
  policy_kwargs: "dict(net_arch=[64, 64, 32], activation_fn=nn.ReLU, features_extractor_class=RBFFeaturesExtractor,
    features_extractor_kwargs=dict(n_centers=(10, 10)), planner_class='pso', planner_kwargs=dict(n_particles=50,
    n_iterations=3, c1=0.5, c2=0.5, w=0.3, n_neighbors=20, plan_length=10))"
  learning_rate: 0.001  # Table I: critic learning rate 1e-3
  buffer_size: 150000  # Table I: replay buffer size 1.5e5
  batch_size: 256  # Table I: training batch size 256
  gamma: 0.95  # Table I: discount factor 0.95
  train_freq: [1, "episode"]  # paper, Algorithm 1: the critic is updated at the end of each episode
  gradient_steps: 1  # paper, Algorithm 1: one batch update per episode
  tau: 1.0  # not in Table I: the critic bootstraps from itself (no target network), as in the paper's code
  dynamics_model: learned  # paper: a world model pretrained without reward from random exploration, then frozen
  dynamics_kwargs: {train_freq: 0}  # frozen after that first fit, as in the paper (PIP's default keeps it learning online)
  learning_starts: 1000  # not in Table I: random-exploration steps the world model is fitted on

SparsePendulum-v0:
  n_timesteps: 2000000  # Table I: 2e4 episodes x 100 max steps
  policy: MlpPolicy
  # Table I: critic 1024-512-256, relu, over 5x5x17 radial basis units; PSO 50 particles, 3 iterations, c1 = c2 = 1.4,
  # w = 0.7, neighbourhood 20, plan length 5
  policy_kwargs: "dict(net_arch=[1024, 512, 256], activation_fn=nn.ReLU, features_extractor_class=RBFFeaturesExtractor,
    features_extractor_kwargs=dict(n_centers=(5, 5, 17)), planner_class='pso', planner_kwargs=dict(n_particles=50,
    n_iterations=3, c1=1.4, c2=1.4, w=0.7, n_neighbors=20, plan_length=5))"
  learning_rate: 0.001  # Table I: critic learning rate 1e-3
  buffer_size: 1000000  # Table I: replay buffer size 1e6
  batch_size: 256  # Table I: training batch size 256
  gamma: 0.95  # Table I: discount factor 0.95
  train_freq: [1, "episode"]  # paper, Algorithm 1: the critic is updated at the end of each episode
  gradient_steps: 1  # paper, Algorithm 1: one batch update per episode
  tau: 1.0  # not in Table I: the critic bootstraps from itself (no target network), as in the paper's code
  dynamics_model: learned  # paper: a world model pretrained without reward from random exploration, then frozen
  dynamics_kwargs: {train_freq: 0}  # frozen after that first fit, as in the paper (PIP's default keeps it learning online)
  learning_starts: 1000  # not in Table I: random-exploration steps the world model is fitted on
