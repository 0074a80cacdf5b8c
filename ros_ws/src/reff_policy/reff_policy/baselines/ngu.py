"""
NGU's intrinsic reward (Badia et al. 2020, "Never Give Up").

r_int = r_episodic * min(max(alpha, 1), L):

* r_episodic: the novelty of the new state's embedding among the embeddings of
  the states already seen in this episode. With the k nearest neighbours' squared
  distances d^2, normalised by their running mean d_m^2 and less the cluster
  distance xi, K = eps / (d^2 / d_m^2 + eps) and r_episodic = 1 / (sqrt(sum K) + c),
  or 0 when sqrt(sum K) + c > s_max. The embedding is trained by inverse dynamics
  (predicting a_t from the embeddings of s_t and s_{t+1}; a regression here, the
  actions being continuous).
* alpha: the life-long novelty, 1 + (err - mean err) / std err of a random
  network distillation (RND) predictor on s_{t+1}.

r_int is then standardised by its running mean and standard deviation and
clamped to [-1, 1] (ours). Unnormalised, the episodic term is about
1 / sqrt(k * eps) ~ 10 for states at the typical neighbour distance, which swamps
the sparse r_ext even at beta = 0.3; divided by its std alone (RLLTE's "rms") it
sat at the clamp (a mean of 0.997-0.999 per step in updates 35-38 of a navigation1
run): a constant reward for staying alive, which taught the robot to avoid the
goal that ends the episode (0% training success at 1.5M steps). Centred, the
novelty ranking is kept and the survival bias goes.

On-policy, per rollout: the episodic memory of step t of env n is every state of
that env's episode up to s_t, including the part of the episode that began in an
earlier rollout (its observations are carried over and embedded afresh).
"""

import numpy as np
import torch
from torch import nn

from reff_policy.baselines.baseline_config import NGUConfig
from reff_policy.baselines.transitions import ExplorationBonus, RunningMeanStd, Transitions

MAX_CARRY = 1000
"""The longest episode prefix carried into the next rollout (the episode limit)."""
CLIP = 5.0
"""Standardised observations are clipped to +-CLIP (RND's convention)."""


def episodic_novelty(squared_distances: torch.Tensor, mean_squared_distance: float,
                     config: NGUConfig) -> torch.Tensor:
    """Return r_episodic from each query's k nearest squared distances (rows; inf = none).

    ``mean_squared_distance`` is d_m^2, the running mean of the neighbours' squared
    distances.
    """
    if not mean_squared_distance > 0:
        raise ValueError(f'mean_squared_distance must be positive, got {mean_squared_distance}')
    normalised = squared_distances / mean_squared_distance
    normalised = (normalised - config.cluster_distance).clamp(min=0.0)
    kernel = config.kernel_epsilon / (normalised + config.kernel_epsilon)
    kernel = torch.where(torch.isfinite(squared_distances), kernel, torch.zeros_like(kernel))
    similarity = torch.sqrt(kernel.sum(-1)) + config.pseudo_count
    return torch.where(similarity > config.max_similarity, torch.zeros_like(similarity),
                       1.0 / similarity)


def lifelong_modulation(errors: torch.Tensor, mean: float, std: float,
                        max_modulation: float) -> torch.Tensor:
    """Return min(max(1 + (err - mean) / std, 1), L), NGU's life-long multiplier."""
    alpha = 1.0 + (errors - mean) / max(std, 1e-8)
    return alpha.clamp(1.0, max_modulation)


def nearest_squared_distances(queries: torch.Tensor, query_episodes: torch.Tensor,
                              query_limits: torch.Tensor, memory: torch.Tensor,
                              memory_episodes: torch.Tensor, k: int) -> torch.Tensor:
    """Return (queries, k) squared distances to each query's k nearest memory rows.

    Only rows of the query's episode with an index <= its limit count; inf marks
    missing neighbours.
    """
    distances = torch.cdist(queries, memory).pow(2)
    index = torch.arange(memory.shape[0])
    valid = ((memory_episodes[None, :] == query_episodes[:, None])
             & (index[None, :] <= query_limits[:, None]))
    distances = distances.masked_fill(~valid, float('inf'))
    count = min(k, memory.shape[0])
    nearest = distances.topk(count, dim=-1, largest=False).values
    if count < k:
        pad = torch.full((queries.shape[0], k - count), float('inf'))
        nearest = torch.cat([nearest, pad], -1)
    return nearest


def _mlp(inputs: int, hidden: int, outputs: int) -> nn.Sequential:
    return nn.Sequential(nn.Linear(inputs, hidden), nn.ReLU(), nn.Linear(hidden, hidden),
                         nn.ReLU(), nn.Linear(hidden, outputs))


class NGUBonus(ExplorationBonus):
    """Episodic k-NN novelty in an inverse-dynamics embedding, times RND novelty."""

    def __init__(self, observation_size: int, action_size: int, config: NGUConfig,
                 seed: int = 0) -> None:
        """Create the embedding, inverse-dynamics head, RND target and predictor."""
        torch.manual_seed(seed)
        self.config = config
        self.weight = config.weight
        self.embedding = _mlp(observation_size, config.hidden, config.embedding_size)
        self.inverse = _mlp(2 * config.embedding_size, config.hidden, action_size)
        self.target = _mlp(observation_size, config.hidden, config.embedding_size)
        for parameter in self.target.parameters():
            parameter.requires_grad_(False)
        self.predictor = _mlp(observation_size, config.hidden, config.embedding_size)
        self.optimizer = torch.optim.Adam(
            [*self.embedding.parameters(), *self.inverse.parameters(),
             *self.predictor.parameters()], lr=config.learning_rate)
        self.statistics = RunningMeanStd((observation_size,))
        self.errors = RunningMeanStd()
        self.mean_squared_distance = RunningMeanStd()
        self.rewards = RunningMeanStd()
        self.carry: list[torch.Tensor] | None = None
        self.generator = torch.Generator().manual_seed(seed)

    def _standardise(self, observation: torch.Tensor) -> torch.Tensor:
        return self.statistics.normalize(observation).clamp(-CLIP, CLIP)

    def compute(self, batch: Transitions) -> np.ndarray:
        """Return r_episodic * alpha per transition."""
        steps, envs = batch.ends.shape
        config = self.config
        if self.carry is None:
            self.carry = [torch.zeros((0, batch.observations.shape[-1]))] * envs
        # Episode number of each step within the rollout: it changes after an end.
        episodes = torch.cumsum(batch.ends.long(), 0) - batch.ends.long()
        nearest = []
        carries = []
        with torch.no_grad():
            for n in range(envs):
                carry = self.carry[n]
                memory_raw = torch.cat([carry, batch.observations[:, n]])
                memory_episodes = torch.cat([torch.zeros(len(carry), dtype=torch.long),
                                             episodes[:, n]])
                memory = self.embedding(self._standardise(memory_raw))
                queries = self.embedding(self._standardise(batch.next_observations[:, n]))
                limits = len(carry) + torch.arange(steps)
                nearest.append(nearest_squared_distances(
                    queries, episodes[:, n], limits, memory, memory_episodes, config.k))
                last = memory_episodes == episodes[-1, n]
                if batch.ends[-1, n]:
                    carries.append(memory_raw[:0])
                else:
                    carries.append(memory_raw[last][-MAX_CARRY:])
            squared = torch.stack(nearest, 1)  # (steps, envs, k)
            finite = squared[torch.isfinite(squared)]
            self.mean_squared_distance.update(finite.reshape(-1, 1).squeeze(-1))
            mean_squared = max(float(self.mean_squared_distance.mean), 1e-8)
            episodic = episodic_novelty(squared, mean_squared, config)
            standardised = self._standardise(batch.flat('next_observations'))
            errors = (self.predictor(standardised) - self.target(standardised)).pow(2).sum(-1)
            self.errors.update(errors)
            alpha = lifelong_modulation(errors, float(self.errors.mean),
                                        float(torch.sqrt(self.errors.var)),
                                        config.max_modulation).reshape(steps, envs)
        self.carry = carries
        reward = episodic * alpha
        self.rewards.update(reward.reshape(-1))
        reward = self.rewards.normalize(reward).clamp(-1.0, 1.0)
        return reward.numpy().astype(np.float64)

    def update(self, batch: Transitions) -> dict[str, float]:
        """Refresh the statistics; train the embedding by inverse dynamics and RND's predictor."""
        observations = batch.flat('observations')
        next_observations = batch.flat('next_observations')
        actions = batch.flat('actions').clamp(-1.0, 1.0)
        self.statistics.update(next_observations)
        current, following = self._standardise(observations), self._standardise(next_observations)
        count, size = current.shape[0], self.config.minibatch_size
        inverse_total = rnd_total = 0.0
        steps = 0
        for _ in range(self.config.epochs):
            order = torch.randperm(count, generator=self.generator)
            for start in range(0, count, size):
                index = order[start:start + size]
                embedded = torch.cat([self.embedding(current[index]),
                                      self.embedding(following[index])], -1)
                inverse_loss = (self.inverse(embedded) - actions[index]).pow(2).sum(-1).mean()
                rnd_loss = (self.predictor(following[index])
                            - self.target(following[index])).pow(2).sum(-1).mean()
                self.optimizer.zero_grad()
                (inverse_loss + rnd_loss).backward()
                self.optimizer.step()
                inverse_total += inverse_loss.item()
                rnd_total += rnd_loss.item()
                steps += 1
        return {'inverse_dynamics_loss': inverse_total / max(steps, 1),
                'rnd_loss': rnd_total / max(steps, 1)}
