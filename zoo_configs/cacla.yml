# CACLA (van Hasselt & Wiering 2007) with the settings of Wulur et al. (IJCNN 2021), Table I: the paper's baseline.
# Used by `sb3-pip train --algo cacla` unless -conf/--conf-file is given.
# Exploration noise: Table I gives its standard deviation in the environment's action units; rl-zoo's noise_std is in
# SB3's scaled action space [-1, 1], so noise_std below = Table I's value / half the action range.
# Values Table I does not give are CACLA's defaults and say so.

ContinuousGridWorld-v0:
  n_timesteps: 300000  # Table I: 2e4 episodes x 15 max steps
  policy: MlpPolicy
  # Table I: actor and critic 64-64-32 over 10x10 radial basis units; actor activation tanh, critic relu
  policy_kwargs: "dict(net_arch=[64, 64, 32], activation_fn=nn.ReLU, actor_activation_fn=nn.Tanh,
    features_extractor_class=RBFFeaturesExtractor, features_extractor_kwargs=dict(n_centers=(10, 10)))"
  learning_rate: 0.001  # Table I: critic learning rate 1e-3 (also the actor's: Table I actor learning rate 1e-3)
  buffer_size: 150000  # Table I: replay buffer size 1.5e5
  batch_size: 256  # Table I: training batch size 256
  gamma: 0.95  # Table I: discount factor 0.95
  noise_type: normal
  noise_std: 0.1  # Table I: exploration noise 0.01 (action units) / half range 0.1 (actions in [-0.1, 0.1])
  train_freq: [1, "episode"]  # not in Table I (CACLA's default, as for PIP): one update at the end of each episode
  gradient_steps: 1  # not in Table I: CACLA's default
  tau: 1.0  # not in Table I (CACLA's default): the critic bootstraps from itself, as PIP's does
  learning_starts: 100  # not in Table I: CACLA's default

SparsePendulum-v0:
  n_timesteps: 2000000  # Table I: 2e4 episodes x 100 max steps
  policy: MlpPolicy
  # Table I: actor and critic 1024-512-256 over 5x5x17 radial basis units; actor activation tanh, critic relu
  policy_kwargs: "dict(net_arch=[1024, 512, 256], activation_fn=nn.ReLU, actor_activation_fn=nn.Tanh,
    features_extractor_class=RBFFeaturesExtractor, features_extractor_kwargs=dict(n_centers=(5, 5, 17)))"
  learning_rate: 0.001  # Table I: critic learning rate 1e-3 (also the actor's: Table I actor learning rate 1e-3)
  buffer_size: 1000000  # Table I: replay buffer size 1e6
  batch_size: 256  # Table I: training batch size 256
  gamma: 0.95  # Table I: discount factor 0.95
  noise_type: normal
  noise_std: 0.25  # Table I: exploration noise 0.5 (action units) / half range 2 (torque in [-2, 2])
  train_freq: [1, "episode"]  # not in Table I (CACLA's default, as for PIP): one update at the end of each episode
  gradient_steps: 1  # not in Table I: CACLA's default
  tau: 1.0  # not in Table I (CACLA's default): the critic bootstraps from itself, as PIP's does
  learning_starts: 100  # not in Table I: CACLA's default

# Every other environment: the library's defaults, for the budget of learn() without an argument (rl-zoo reads this
# section for an id the file has no section for; -n sets another budget)
default:
  n_timesteps: 10000
  policy: MlpPolicy
