"""MAPPO's actor-critic for SB3's ``PPO``: the actor sees only the agent's own observation, the critic
also the world's global state (centralised training, decentralised execution).

The observation is [agent part (``actor_dim`` entries), global state] (``agent_vec_env.AgentObservation``
with ``central=True``: the agent-specific global state of MAPPO). ``CentralCriticPolicy`` is SB3's
``ActorCriticPolicy`` whose MLP extractor feeds the policy network the first ``actor_dim`` features
and the value network all of them, so actions never depend on the state part (zeros at deployment,
where no global state is needed).
"""

from __future__ import annotations

import torch as th
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.torch_layers import MlpExtractor


class CentralCriticExtractor(MlpExtractor):
    """``MlpExtractor`` whose policy network reads only features[..., :actor_dim]."""

    def __init__(self, feature_dim: int, net_arch, activation_fn, device, actor_dim: int):
        if not 0 < actor_dim < feature_dim:
            raise ValueError(f"actor_dim must be in (0, {feature_dim}) (the observation's agent part), got {actor_dim}")
        super().__init__(feature_dim, net_arch, activation_fn, device)
        actor = MlpExtractor(actor_dim, net_arch, activation_fn, device)
        self.policy_net, self.latent_dim_pi, self.actor_dim = actor.policy_net, actor.latent_dim_pi, int(actor_dim)

    def forward(self, features: th.Tensor) -> tuple[th.Tensor, th.Tensor]:
        return self.forward_actor(features), self.forward_critic(features)

    def forward_actor(self, features: th.Tensor) -> th.Tensor:
        return self.policy_net(features[..., : self.actor_dim])


class CentralCriticPolicy(ActorCriticPolicy):
    """``ActorCriticPolicy`` with a ``CentralCriticExtractor`` (``actor_dim``: the agent part's size)."""

    def __init__(self, *args, actor_dim: int, **kwargs):
        self.actor_dim = int(actor_dim)
        super().__init__(*args, **kwargs)

    def _build_mlp_extractor(self) -> None:
        self.mlp_extractor = CentralCriticExtractor(
            self.features_dim, self.net_arch, self.activation_fn, self.device, self.actor_dim
        )

    def _get_constructor_parameters(self) -> dict:
        return {**super()._get_constructor_parameters(), "actor_dim": self.actor_dim}
