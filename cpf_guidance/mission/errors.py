"""The error of a mission that cannot fly: every problem found, at once."""

from __future__ import annotations

from cpf_guidance.problems import ConfigError

__all__ = ["MissionError"]


class MissionError(ConfigError):
    """A mission that cannot fly; ``problems`` lists every (field, reason)."""
