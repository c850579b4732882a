"""make_status, the per-step constructor of AgentStatus, makes exactly what the dataclass's own does."""

import dataclasses
import math
import pickle

import pytest

from cpf_guidance.core.agent import AgentStatus, make_status


def _values():
    floats = [1.5, -2.25, 3e5, -0.0, 1e-300, math.inf, -7.0, 0.125, 9.75, 12.0, -0.5, 0.3, 21.0]
    return (*floats, True, False, True)


def test_make_equals_the_dataclass_constructor_field_by_field():
    vals = _values()
    a, b = make_status(*vals), AgentStatus(*vals)
    assert a == b and hash(a) == hash(b) and repr(a) == repr(b)
    names = [f.name for f in dataclasses.fields(AgentStatus)]
    assert AgentStatus.__slots__ == tuple(names)  # every field, in order, and nothing else
    for name, v in zip(names, vals, strict=True):
        assert getattr(a, name) is v


def test_made_status_is_frozen_and_pickles():
    a = make_status(*_values())
    with pytest.raises(dataclasses.FrozenInstanceError):
        a.t_s = 0.0  # type: ignore[misc]
    assert pickle.loads(pickle.dumps(a)) == a
    assert dataclasses.replace(a, t_s=4.0) == AgentStatus(4.0, *_values()[1:])
