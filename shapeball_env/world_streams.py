"""One random stream per world, drawn for a whole batch at once: episode draws with no per-world loop.

A world's stream is SplitMix64 (Steele, Lea & Flood 2014; the generator of Java's SplittableRandom):
a 64-bit state advanced by a fixed odd constant, each output a bijective mix of the state. So the
m numbers of k worlds are a few vectorised uint64 operations, and a world's numbers depend only on
its key and on how many it has drawn, never on the batch size or on which worlds reset with it.
Keys come from the envs' Gymnasium generators when they are seeded (``WorldStreams.seed``): a vector
env's world seeded s + w draws the episodes of a single env seeded s + w.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

_GAMMA = 0x9E3779B97F4A7C15  # 2^64 / golden ratio, odd
_MASK = (1 << 64) - 1
_STEPS = np.array([(_GAMMA * i) & _MASK for i in range(1, 65)], dtype=np.uint64)  # GAMMA * (1..64) mod 2^64


def _mix(z: np.ndarray) -> np.ndarray:
    """SplitMix64's output function (uint64 arrays; products wrap mod 2^64)."""
    z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    return z ^ (z >> np.uint64(31))


def key_from(rng: np.random.Generator) -> np.uint64:
    """A stream key from a Gymnasium / numpy generator (one 64-bit draw)."""
    return rng.integers(0, _MASK, dtype=np.uint64, endpoint=True)


class WorldStreams:
    """The states (num_worlds,) uint64 of every world's stream; ``seed`` keys them, ``draw`` reads them."""

    def __init__(self, num_worlds: int):
        self.state = np.zeros(num_worlds, dtype=np.uint64)
        self.keyed = np.zeros(num_worlds, dtype=bool)

    def seed(self, worlds: Sequence[int] | np.ndarray, rngs: Sequence[np.random.Generator]) -> None:
        """Key ``worlds`` from their generators (one each): where an env is seeded, not at every reset."""
        worlds = np.asarray(worlds, dtype=np.intp)
        if len(rngs) != len(worlds):
            raise ValueError(f"need one generator per world, got {len(rngs)} for {len(worlds)}")
        self.state[worlds] = [key_from(rng) for rng in rngs]
        self.keyed[worlds] = True

    def draw(self, worlds: Sequence[int] | np.ndarray) -> WorldDraw:
        """The draws of one reset of ``worlds`` (distinct, keyed)."""
        worlds = np.asarray(worlds, dtype=np.intp)
        if not np.all(self.keyed[worlds]):
            raise RuntimeError(f"world(s) {worlds[~self.keyed[worlds]].tolist()} have no key yet: seed them first")
        return WorldDraw(self, worlds)

    def random(self, worlds: np.ndarray, m: int) -> np.ndarray:
        """(len(worlds), m) doubles uniform in [0, 1), the next m of each world's stream."""
        out = np.empty((len(worlds), m))
        state = self.state[worlds]
        for start in range(0, m, len(_STEPS)):
            n = min(len(_STEPS), m - start)
            z = _mix(state[:, None] + _STEPS[None, :n])
            out[:, start : start + n] = (z >> np.uint64(11)) * 2.0**-53
            state = state + _STEPS[n - 1]
        self.state[worlds] = state
        return out


class WorldDraw:
    """Random numbers for a set of worlds, world by world from their own streams (leading axis k)."""

    def __init__(self, streams: WorldStreams, worlds: np.ndarray):
        self.streams, self.worlds = streams, worlds

    @classmethod
    def of(cls, rng: np.random.Generator) -> WorldDraw:
        """One world's draws keyed from ``rng`` (the single-episode API: ``Task.draw``)."""
        streams = WorldStreams(1)
        streams.seed([0], [rng])
        return cls(streams, np.zeros(1, dtype=np.intp))

    @property
    def k(self) -> int:
        return len(self.worlds)

    def subset(self, index: np.ndarray) -> WorldDraw:
        """The draws of ``self.worlds[index]`` only (the others' streams do not move)."""
        return WorldDraw(self.streams, self.worlds[index])

    def random(self, shape: tuple[int, ...] = ()) -> np.ndarray:
        """(k, *shape) uniform in [0, 1)."""
        m = int(np.prod(shape, dtype=np.int64))
        return self.streams.random(self.worlds, m).reshape((self.k, *shape))

    def uniform(self, low, high, shape: tuple[int, ...] = ()) -> np.ndarray:
        """(k, *shape) uniform in [low, high)."""
        return low + (high - low) * self.random(shape)

    def integers(self, high: int) -> np.ndarray:
        """(k,) int64 uniform in [0, high)."""
        return np.minimum((self.random() * high).astype(np.int64), high - 1)

    def generators(self) -> list[np.random.Generator]:
        """A numpy generator per world, seeded from its stream (for tasks that draw one episode at a time)."""
        keys = (self.streams.random(self.worlds, 2) * 2.0**53).astype(np.uint64)
        return [np.random.default_rng([int(a), int(b)]) for a, b in keys]
