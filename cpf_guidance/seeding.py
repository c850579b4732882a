"""Every random stream of a run comes from the mission seed, never from a global RNG.

A stream is named by (mission seed, aircraft id, purpose); the same triple always gives the
same numbers, and different purposes (estimation noise, turbulence, link faults) never share a
stream, so turning one on does not shift another.
"""

from __future__ import annotations

import zlib

import numpy as np

__all__ = ["rng", "int_seed"]


def _key(seed: int, aircraft: int, purpose: str) -> list[int]:
    return [int(seed), int(aircraft), zlib.crc32(purpose.encode())]


def rng(seed: int, aircraft: int, purpose: str) -> np.random.Generator:
    """A generator for one (seed, aircraft, purpose) stream."""
    return np.random.default_rng(np.random.SeedSequence(_key(seed, aircraft, purpose)))


def int_seed(seed: int, aircraft: int, purpose: str, bits: int = 31) -> int:
    """A non-negative integer seed (for JSBSim's ``simulation/randomseed`` and the like)."""
    state = np.random.SeedSequence(_key(seed, aircraft, purpose)).generate_state(1, np.uint64)
    return int(state[0] % (1 << bits))
