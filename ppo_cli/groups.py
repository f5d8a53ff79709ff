"""Which agents share a network (``algo.parameter_sharing`` and ``algo.groups``).

A group is a set of agents with one actor, one critic, one optimizer and one value
normalization between them. ``all`` puts every agent in one group (the seed paper), ``none``
gives each agent its own, and ``group`` (the default) groups agents that share observation
and action spaces and a name prefix (``adversary_0, adversary_1`` vs ``agent_0``), or takes
the groups given in ``algo.groups``. On an env whose agents share their spaces and name prefix
(simple_spread's ``agent_0..2``, a single-agent env), ``group`` is ``all``.
"""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import gymnasium as gym

from ppo_cli.errors import ConfigError


@dataclass(frozen=True)
class Group:
    name: str
    agents: tuple[str, ...]
    indices: tuple[int, ...]  # positions of ``agents`` in the env's agent order


def name_prefix(agent: str) -> str:
    """``adversary_0`` -> ``adversary``; a name without a numeric suffix is its own prefix;
    names that are numbers alone (``0``, ``1``) share the prefix ``agents``."""
    if re.fullmatch(r"\d+", agent):
        return "agents"
    return re.sub(r"[_-]?\d+$", "", agent) or agent


def _describe(space: gym.Space[Any]) -> str:
    return str(space).replace("\n", " ")


def make_groups(
    agents: Sequence[str],
    observation_spaces: Mapping[str, gym.Space[Any]],
    action_spaces: Mapping[str, gym.Space[Any]],
    sharing: str,
    explicit: Mapping[str, Sequence[str]] | None = None,
) -> list[Group]:
    """The groups for ``sharing`` (``all|group|none``; ``explicit`` groups, where given, for
    ``group``), in order of their first agent.

    Raises :class:`ConfigError` for explicit groups that name an unknown agent, leave one out
    or name one twice, and for any group whose agents' spaces differ.
    """
    index = {a: i for i, a in enumerate(agents)}
    if explicit and sharing != "group":
        raise ConfigError(f"algo.groups={dict(explicit)!r}: only used with "
                          f"algo.parameter_sharing=group, not {sharing!r}")
    if sharing == "all":
        members: dict[str, list[str]] = {"all": list(agents)}
    elif sharing == "none":
        members = {a: [a] for a in agents}
    elif explicit:
        members = _explicit(agents, explicit)
    else:
        members = {}
        keys: dict[tuple[str, str, str], str] = {}
        for a in agents:
            key = (name_prefix(a), _describe(observation_spaces[a]),
                   _describe(action_spaces[a]))
            if key not in keys:
                name = key[0]
                n = 2
                while name in members:  # same prefix, other spaces
                    name, n = f"{key[0]}_{n}", n + 1
                keys[key] = name
                members[name] = []
            members[keys[key]].append(a)
    groups = [Group(name, tuple(m), tuple(index[a] for a in m)) for name, m in members.items()]
    for g in groups:
        _check_alike(g, observation_spaces, action_spaces, sharing)
    return sorted(groups, key=lambda g: min(g.indices))


def _explicit(agents: Sequence[str], explicit: Mapping[str, Sequence[str]]
              ) -> dict[str, list[str]]:
    known = set(agents)
    seen: dict[str, str] = {}
    members: dict[str, list[str]] = {}
    for name, names in explicit.items():
        if isinstance(names, str) or not names:
            raise ConfigError(f"algo.groups.{name}={names!r}: must be a non-empty list of "
                              f"agent names (agents: {', '.join(agents)})")
        for a in names:
            if a not in known:
                raise ConfigError(f"algo.groups.{name}: {a!r} names no agent of this env "
                                  f"(agents: {', '.join(agents)})")
            if a in seen:
                raise ConfigError(f"algo.groups.{name}: agent {a!r} is already in group "
                                  f"{seen[a]!r}")
            seen[a] = name
        members[name] = list(names)
    left_out = [a for a in agents if a not in seen]
    if left_out:
        raise ConfigError(f"algo.groups={ {k: list(v) for k, v in explicit.items()}!r}: leaves "
                          f"out agent(s) {', '.join(left_out)}; every agent needs a group")
    return members


def _check_alike(group: Group, observation_spaces: Mapping[str, gym.Space[Any]],
                 action_spaces: Mapping[str, gym.Space[Any]], sharing: str) -> None:
    first = group.agents[0]
    for a in group.agents[1:]:
        for kind, spaces in (("observation", observation_spaces), ("action", action_spaces)):
            if spaces[a] != spaces[first]:
                hint = ("use algo.parameter_sharing=group (one network per group of alike "
                        "agents) or none" if sharing == "all"
                        else "a group's agents must share their spaces")
                raise ConfigError(
                    f"algo.parameter_sharing={sharing}: agents {first!r} and {a!r} of group "
                    f"{group.name!r} have different {kind} spaces ({_describe(spaces[first])} "
                    f"vs {_describe(spaces[a])}); {hint}")
