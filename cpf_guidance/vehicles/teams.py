"""The team of vehicles a mission flies, by model name (``model.default``, ``--model``).

Every team is a ``dict`` aircraft id → :class:`~cpf_guidance.vehicles.base.Vehicle`, each at
its mission start state, seeded from the mission.
"""

from __future__ import annotations

from collections.abc import Callable

from cpf_guidance.mission import Mission
from cpf_guidance.vehicles.base import Vehicle
from cpf_guidance.vehicles.unicycle_vehicle import make_unicycle_team

__all__ = ["VEHICLE_FACTORIES"]


def _jsbsim_team(mission: Mission) -> dict[int, Vehicle]:
    # imported when asked for: JSBSim is an optional dependency (a companion has none)
    from cpf_guidance.vehicles.jsbsim_team import make_jsbsim_team
    return make_jsbsim_team(mission)


#: model name → the team of a mission
VEHICLE_FACTORIES: dict[str, Callable[[Mission], dict[int, Vehicle]]] = {
    "unicycle": make_unicycle_team,
    "jsbsim": _jsbsim_team,
}
