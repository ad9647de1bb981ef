"""Stable-Baselines3 agents for shapeball (the optional ``rl`` extra: torch, SB3, sb3-contrib, pyyaml).

- ``actions``: action parameterisations (raw normalised heights, the APF's repulsor, a 2-D DCT basis,
  residual on the APF) as pure maps from a policy action (and the raw observation) to heights (mm).
- ``wrappers``: the Gymnasium wrappers that apply them, and a fixed observation scaling.
- ``hyperparams``: rl-zoo3-format YAML per algorithm and env id, and their parser.
- ``train``: training with periodic evaluation, checkpoints, saved config and resume.
- ``loader``: a trained run as a policy with SB3's ``predict`` on the *unwrapped* env's spaces.
- ``sim2real``: the loop from simulation to a display (record, sysid, train around the fit, score).

``shapeball_env`` never imports this package; only its commands ``shapeball train`` (``agents.cli``)
and ``shapeball sim2real`` (``agents.sim2real_cli``) do.
"""
