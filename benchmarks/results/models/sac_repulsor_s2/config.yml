algo: sac
env_id: ShapeBall-v0
seed: 2
n_timesteps: 20000
action: null
action_kwargs: {}
her: false
overrides: {}
hyperparams_file: null
vec_env: dummy
eval_freq: 2000
n_eval_episodes: 4
checkpoint_freq: 5000
torch_threads: 1
hyperparams:
  n_timesteps: 20000
  policy: MultiInputPolicy
  n_envs: 1
  env_wrapper:
  - agents.wrappers.ActionMapWrapper:
      action: repulsor
  - agents.wrappers.ScaleObservation
  env_kwargs:
    config:
      observe_heights: false
      off_surface_penalty: 1000.0
  learning_rate: 0.00073
  buffer_size: 100000
  batch_size: 256
  learning_starts: 1000
  gamma: 0.99
  tau: 0.02
  train_freq: 1
  gradient_steps: 1
  ent_coef: auto
  use_sde: false
  policy_kwargs: dict(net_arch=[128, 128])
versions:
  python: 3.11.7
  stable_baselines3: 2.9.2
  torch: 2.13.0+cpu
  gymnasium: 1.4.0
  shapeball: 0.1.0
