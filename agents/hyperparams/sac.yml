# SAC hyperparameters in rl-zoo3's format (one entry per env id; keys as rl-zoo3 reads them).
# env_wrapper entries are applied in order (first = innermost). ``shapeball train --her`` adds
# HerReplayBuffer (goal envs); ``--action`` replaces the ActionMapWrapper's arguments.

ShapeBall-v2:
  n_timesteps: !!float 2e4
  policy: 'MultiInputPolicy'
  n_envs: 1
  env_wrapper:
    - agents.wrappers.ActionMapWrapper:
        action: repulsor
    - agents.wrappers.ScaleObservation
  env_kwargs:
    config:
      observe_heights: false
      off_surface_penalty: 1000.0
  learning_rate: !!float 7.3e-4
  buffer_size: 100000
  batch_size: 256
  learning_starts: 1000
  gamma: 0.99
  tau: 0.02
  train_freq: 1
  gradient_steps: 1
  ent_coef: 'auto'
  use_sde: false
  policy_kwargs: "dict(net_arch=[128, 128])"

ShapeBallObstacle-v2:
  n_timesteps: !!float 3e4
  policy: 'MultiInputPolicy'
  n_envs: 1
  env_wrapper:
    - agents.wrappers.ActionMapWrapper:
        action: repulsor
    - agents.wrappers.ScaleObservation
  env_kwargs:
    config:
      observe_heights: false
      off_surface_penalty: 1000.0
  learning_rate: !!float 7.3e-4
  buffer_size: 100000
  batch_size: 256
  learning_starts: 1000
  gamma: 0.99
  tau: 0.02
  train_freq: 1
  gradient_steps: 1
  ent_coef: 'auto'
  use_sde: false
  policy_kwargs: "dict(net_arch=[128, 128])"

ShapeBallVelocityField-v2:
  n_timesteps: !!float 2e4
  policy: 'MlpPolicy'
  n_envs: 1
  env_wrapper:
    - agents.wrappers.ActionMapWrapper:
        action: repulsor
    - agents.wrappers.ScaleObservation
  env_kwargs:
    config:
      observe_heights: false
  learning_rate: !!float 7.3e-4
  buffer_size: 100000
  batch_size: 256
  learning_starts: 1000
  gamma: 0.99
  tau: 0.02
  train_freq: 1
  gradient_steps: 1
  ent_coef: 'auto'
  use_sde: false
  policy_kwargs: "dict(net_arch=[128, 128])"

ShapeBallLimitCycle-v2:
  n_timesteps: !!float 2e4
  policy: 'MlpPolicy'
  n_envs: 1
  env_wrapper:
    - agents.wrappers.ActionMapWrapper:
        action: repulsor
    - agents.wrappers.ScaleObservation
  env_kwargs:
    config:
      observe_heights: false
  learning_rate: !!float 7.3e-4
  buffer_size: 100000
  batch_size: 256
  learning_starts: 1000
  gamma: 0.99
  tau: 0.02
  train_freq: 1
  gradient_steps: 1
  ent_coef: 'auto'
  use_sde: false
  policy_kwargs: "dict(net_arch=[128, 128])"
