# PPO hyperparameters in rl-zoo3's format (one entry per env id; keys as rl-zoo3 reads them).
# env_wrapper entries are applied in order (first = innermost). ``shapeball train --action`` replaces
# the ActionMapWrapper's arguments; ``--hyperparams key=value`` overrides any key.
# Budget note: tuned to learn something in 2e4-3e4 steps on 2 CPU cores, not to the paper's level.
# rl-zoo3 reads this file as it is (then ``shapeball evaluate --policy logs/ppo/ShapeBall-v2_1`` scores the run):
#   python -m rl_zoo3.train --algo ppo --env ShapeBall-v2 --gym-packages shapeball_env -conf agents/hyperparams/ppo.yml -f logs
ShapeBall-v2:
  n_timesteps: !!float 2e4
  policy: 'MultiInputPolicy'
  n_envs: 2
  env_wrapper:
    - agents.wrappers.ActionMapWrapper:
        action: repulsor
    - agents.wrappers.ScaleObservation
  env_kwargs:
    config:
      observe_heights: false
      off_surface_penalty: 1000.0
  n_steps: 512
  batch_size: 128
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  learning_rate: !!float 3e-4
  ent_coef: 0.0
  clip_range: 0.2
  policy_kwargs: "dict(net_arch=dict(pi=[64, 64], vf=[64, 64]), log_std_init=-0.5)"

ShapeBallObstacle-v2:
  n_timesteps: !!float 3e4
  policy: 'MultiInputPolicy'
  n_envs: 2
  env_wrapper:
    - agents.wrappers.ActionMapWrapper:
        action: repulsor
    - agents.wrappers.ScaleObservation
  env_kwargs:
    config:
      observe_heights: false
      off_surface_penalty: 1000.0
  n_steps: 512
  batch_size: 128
  n_epochs: 10
  gamma: 0.99
  learning_rate: !!float 3e-4
  policy_kwargs: "dict(net_arch=dict(pi=[64, 64], vf=[64, 64]), log_std_init=-0.5)"

ShapeBallVelocityField-v2:
  n_timesteps: !!float 2e4
  policy: 'MlpPolicy'
  n_envs: 2
  env_wrapper:
    - agents.wrappers.ActionMapWrapper:
        action: repulsor
    - agents.wrappers.ScaleObservation
  env_kwargs:
    config:
      observe_heights: false
  n_steps: 512
  batch_size: 128
  gamma: 0.98
  learning_rate: !!float 3e-4
  policy_kwargs: "dict(net_arch=dict(pi=[64, 64], vf=[64, 64]), log_std_init=-0.5)"

ShapeBallLimitCycle-v2:
  n_timesteps: !!float 3e4
  policy: 'MlpPolicy'
  n_envs: 2
  env_wrapper:
    - agents.wrappers.ActionMapWrapper:
        action: repulsor
    - agents.wrappers.ScaleObservation
  env_kwargs:
    config:
      observe_heights: false
  n_steps: 512
  batch_size: 128
  gamma: 0.98
  learning_rate: !!float 3e-4
  policy_kwargs: "dict(net_arch=dict(pi=[64, 64], vf=[64, 64]), log_std_init=-0.5)"
