"""Mission files: YAML → validated, frozen mission objects → the agents' frozen parameters.

A mission names the team (aircraft, airframes, formation offsets, start states), the reference
path, the speed assignment, the guidance gains and limits, the coordination (mode, β, μ,
lower bound, refresh, topology), the environment (wind, turbulence, noise, seed), the network
(loss, delay) and the session (duration, rates). Units are part of every key name
(``heading_deg``, ``vd_mps``); radians and SI are what the rest of the code sees.

Validation reports every problem it finds at once, each as (field path, reason):
unknown keys (with the nearest known key, since a wrong unit is usually a wrong suffix), wrong
types, values out of range, a disconnected topology, a formation offset inside a turn radius,
rates that do not divide the clock. :class:`MissionError` carries the list; ``cpf check``
prints it.

One concept a module: :mod:`.schema` (the file's pydantic models), :mod:`.errors` (the
mission's error; its problems are :mod:`cpf_guidance.problems`), :mod:`.checks` (the
checks that span fields), :mod:`.build` (path, topology, airframe limits, agent
parameters, stand-in clocks),
:mod:`.overrides` (``--set`` and the campaign's axes), :mod:`.load` (files to missions),
:mod:`.faults` (the fault timeline and the link fault model). This module only gathers
their public names.
"""

from cpf_guidance.mission.build import (
    aircraft_path,
    airframe_limits,
    airframe_spec,
    build_agent_params,
    guard_limits,
    known_airframe,
    mission_graph,
    reference_path,
    standin_boot_us,
    standin_unix_epoch_us,
)
from cpf_guidance.mission.load import (
    default_mission_path,
    load_mission,
    mission_with,
    parse_mission,
    read_mission_data,
    read_yaml_mapping,
    resolve_paths,
)
from cpf_guidance.mission.overrides import apply_overrides, set_path
from cpf_guidance.mission.errors import MissionError
from cpf_guidance.problems import ConfigError, Problem, suggest_key
from cpf_guidance.mission.schema import FaultKind, Mission

__all__ = [
    "Mission",
    "MissionError",
    "ConfigError",
    "Problem",
    "load_mission",
    "parse_mission",
    "mission_with",
    "read_mission_data",
    "read_yaml_mapping",
    "resolve_paths",
    "apply_overrides",
    "set_path",
    "suggest_key",
    "build_agent_params",
    "guard_limits",
    "reference_path",
    "aircraft_path",
    "mission_graph",
    "default_mission_path",
    "known_airframe",
    "airframe_limits",
    "airframe_spec",
    "standin_boot_us",
    "standin_unix_epoch_us",
    "FaultKind",
]
