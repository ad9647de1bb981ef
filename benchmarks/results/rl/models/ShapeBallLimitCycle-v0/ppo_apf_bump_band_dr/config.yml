algo: ppo
env_id: ShapeBallLimitCycle-v0
seed: 2
n_timesteps: 1000000
action: apf_bump
action_kwargs: {}
her: false
overrides:
  env_kwargs:
    config:
      observe_heights: false
      task_params:
        reward_type: band
      display:
        randomization:
          damping_per_s:
          - 0.0
          - 1.0
          latency_s:
          - 0.0
          - 0.2
          actuator_tau_s:
          - 0.01
          - 0.1
          gain_spread:
          - 0.0
          - 0.1
  policy_kwargs: dict(net_arch=dict(pi=[64, 64], vf=[64, 64]), log_std_init=-1.0)
hyperparams_file: agents/hyperparams/ppo_batched.yml
vec_env: dummy
backend: analytic
n_envs: null
eval_freq: 50000
n_eval_episodes: 32
checkpoint_freq: 200000
torch_threads: 1
hyperparams:
  n_timesteps: 1000000
  policy: MlpPolicy
  n_envs: 256
  normalize: dict(norm_obs=False, norm_reward=True)
  env_wrapper:
  - agents.wrappers.ActionMapWrapper:
      action: apf_bump
  - agents.wrappers.ScaleObservation
  env_kwargs:
    config:
      observe_heights: false
      task_params:
        reward_type: band
      display:
        randomization:
          damping_per_s:
          - 0.0
          - 1.0
          latency_s:
          - 0.0
          - 0.2
          actuator_tau_s:
          - 0.01
          - 0.1
          gain_spread:
          - 0.0
          - 0.1
  n_steps: 64
  batch_size: 1024
  n_epochs: 10
  gamma: 0.98
  gae_lambda: 0.95
  learning_rate: 0.0003
  ent_coef: 0.0
  clip_range: 0.2
  policy_kwargs: dict(net_arch=dict(pi=[64, 64], vf=[64, 64]), log_std_init=-1.0)
versions:
  python: 3.11.7
  stable_baselines3: 2.9.2
  torch: 2.13.0+cpu
  gymnasium: 1.4.0
  shapeball: 0.1.0
