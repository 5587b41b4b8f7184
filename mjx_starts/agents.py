"""The agents by their config name: the module that builds each (``make(cfg, env)``, on `mjx_starts.loop`)
and the config section it reads. The config's ``agent`` choices are this registry's keys, and the runner
builds the agent from it (`runner.agent_module`); a new agent is its module, its section in
`mjx_starts.config` and a line here.

A table of names only, importing nothing of the package: the config reads it, and the agents (which
import the config) are imported by the runner when one is built."""

from __future__ import annotations

from typing import NamedTuple


class Agent(NamedTuple):
  module: str  # the module whose make(cfg, env) builds the agent
  section: str  # its config section (with `num_envs`: the envs it steps)


AGENTS = {
  "ppo": Agent("mjx_starts.ppo", "ppo"),
  "ddpg": Agent("mjx_starts.ddpg", "ddpg"),
}


def get(name: str) -> Agent:
  """The agent registered as `name`; a `ValueError` naming the allowed ones otherwise."""
  if name not in AGENTS:
    raise ValueError(f"agent: got {name!r}; allowed: {', '.join(AGENTS)}")
  return AGENTS[name]


def section(cfg):
  """The config section of `cfg.agent` (its hyperparameters, `num_envs` among them)."""
  return getattr(cfg, get(cfg.agent).section)


def num_envs(cfg) -> int:
  """The envs `cfg.agent` steps."""
  return section(cfg).num_envs
