"""Run configuration: nested frozen dataclasses, loaded from YAML plus `key=value` overrides.

Everything is validated once, up front: an unknown key, a wrong type or an out-of-range value raises
one `ConfigError` naming the key and what is allowed, before anything is traced.
"""

from __future__ import annotations

import dataclasses
import typing
from typing import Optional

import yaml

from mjx_starts import buffers, restarts


class ConfigError(ValueError):
  """A bad configuration value; the message names the key and the allowed values."""


def _field(default, *, choices=None, low=None, above=None, high=None, doc=""):
  """A config field; `low` / `high` are inclusive bounds, `above` an exclusive lower bound."""
  return dataclasses.field(
    default=default, metadata={"choices": choices, "low": low, "above": above, "high": high, "doc": doc}
  )


@dataclasses.dataclass(frozen=True)
class Starts:
  """Start-state buffer and restart settings (paper 4.3; `mjx_starts.restarts`, `mjx_starts.buffers`).

  The choices and ranges are those of the code that implements them (`restarts.BUFFERS`,
  `restarts.MODES`, `buffers.ADMISSIONS`; eps > 0 as the buffers require), so a value the config
  accepts is one the buffers and the restarter accept.
  """

  buffer: str = _field("none", choices=restarts.BUFFERS)
  ratio: float = _field(0.0, low=0.0, high=1.0, doc="share of experienced steps from buffered starts")
  mode: str = _field("slots", choices=restarts.MODES)
  horizon: Optional[int] = _field(None, low=1, doc="flat buffer: steps from a buffered start (null: T)")
  start_after: int = _field(0, low=0, doc="training steps before buffered starts are used")
  min_fill: int = _field(1, low=1, doc="states (flat) or trajectories (episodic) stored before buffered starts")
  # flat buffer
  capacity: int = _field(20_000, low=1)
  prioritized: bool = _field(False)
  alpha: float = _field(0.4, low=0.0)
  eps: float = _field(1e-6, above=0.0)
  store_every: int = _field(1, low=1, doc="keep every k-th step of a rollout's visited states")
  refresh_priorities: bool = _field(
    True,
    doc="prioritized flat buffer: write the TD error of an episode's "
    "first step back as its start state's priority (false: a "
    "state keeps the priority it was stored with)",
  )
  # episodic buffer
  num_main: int = _field(100, low=1)
  num_sub: int = _field(10, low=0)
  episodic_eps: float = _field(1e-8, above=0.0)
  admission: str = _field(
    "beats_lowest",
    choices=buffers.ADMISSIONS,
    doc="replace the lowest-return trajectory when full: on a strictly greater return, also on ties, or never",
  )
  # start pools (see mjx_starts.restarts)
  pool_size: Optional[int] = _field(None, low=1)
  refresh: Optional[int] = _field(None, low=1)


@dataclasses.dataclass(frozen=True)
class PPO:
  """PPO hyperparameters (paper 5; OpenAI Baselines defaults where the paper is silent)."""

  num_envs: int = _field(16, low=1)
  unroll_length: int = _field(128, low=1, doc="steps per env per update")
  num_minibatches: int = _field(32, low=1)
  update_epochs: int = _field(10, low=1)
  learning_rate: float = _field(1e-4, low=0.0)
  gamma: float = _field(0.99, low=0.0, high=1.0)
  gae_lambda: float = _field(0.95, low=0.0, high=1.0)
  clip_eps: float = _field(0.2, low=0.0)
  entropy_coef: float = _field(0.0, low=0.0)
  value_coef: float = _field(0.5, low=0.0)
  max_grad_norm: Optional[float] = _field(0.5, low=0.0, doc="clip gradients to this global norm (null: no clipping)")
  adam_eps: float = _field(1e-5, low=0.0)
  hidden: tuple = _field((64, 64), doc="hidden layers of the policy and value nets, unless set apart below")
  policy_hidden: Optional[tuple] = _field(None, doc="policy MLP hidden layers (null: hidden)")
  value_hidden: Optional[tuple] = _field(None, doc="value MLP hidden layers (null: hidden)")
  activation: str = _field("tanh", choices=("tanh", "swish", "relu"))
  kernel_init: str = _field("orthogonal", choices=("orthogonal", "lecun_uniform"))
  distribution: str = _field(
    "gaussian",
    choices=("gaussian", "tanh_normal"),
    doc="gaussian: clipped normal, free state-independent log-std (Baselines); "
    "tanh_normal: tanh-squashed normal, scale softplus(net) + 0.001 (Brax)",
  )
  init_log_std: float = _field(0.0, doc="gaussian only")
  normalize_obs: bool = _field(True)
  obs_stats_update: str = _field(
    "after",
    choices=("after", "before"),
    doc="fold a rollout's observations into the statistics after the update, or before it (Brax)",
  )
  reward_scaling: float = _field(1.0, low=0.0)
  normalize_advantage: bool = _field(True, doc="per minibatch")
  gae_segment: Optional[int] = _field(
    None,
    low=1,
    doc="GAE over segments of this many steps, each "
    "bootstrapped at its end (null: the whole unroll; Brax: its unroll_length)",
  )
  truncation: str = _field(
    "bootstrap",
    choices=("bootstrap", "mask"),
    doc="bootstrap: a truncated step's TD target uses V(true final obs); mask: its TD error is zeroed (Brax)",
  )
  advantage: str = _field(
    "gae", choices=("gae", "td_lambda"), doc="gae: GAE(lambda); td_lambda: r + gamma * G_lambda(s') - V(s) (Brax)"
  )
  recompute_advantages: bool = _field(
    False,
    doc="recompute advantages and targets with the current value "
    "net in every minibatch, minibatches of whole segments (Brax)",
  )
  deterministic_eval: bool = _field(True, doc="evaluate with the mean action (false: sample)")

  def __post_init__(self):
    if self.gae_segment is not None and self.unroll_length % self.gae_segment:
      raise ConfigError(
        f"ppo.gae_segment: got {self.gae_segment}; allowed: a divisor of ppo.unroll_length ({self.unroll_length})"
      )
    for name in ("hidden", "policy_hidden", "value_hidden"):
      v = getattr(self, name)
      if v is not None and not all(isinstance(h, int) and not isinstance(h, bool) and h >= 1 for h in v):
        raise ConfigError(f"ppo.{name}: got {list(v)!r}; allowed: a list of positive integers")


@dataclasses.dataclass(frozen=True)
class DDPG:
  """DDPG hyperparameters (paper 5.1; OpenAI Baselines' DDPG where the paper is silent)."""

  num_envs: int = _field(1, low=1)
  steps_per_update: int = _field(1, low=1, doc="env steps per env between gradient steps")
  updates_per_step: int = _field(1, low=1)
  batch_size: int = _field(256, low=1)
  replay_capacity: int = _field(1_000_000, low=1)
  warmup_steps: int = _field(1_000, low=0, doc="training steps before the first update")
  actor_lr: float = _field(1e-3, low=0.0)
  critic_lr: float = _field(1e-3, low=0.0)
  gamma: float = _field(0.99, low=0.0, high=1.0)
  polyak: float = _field(0.99, low=0.0, high=1.0)
  hidden: tuple = _field((64, 64, 64))
  param_noise_std: float = _field(0.2, low=0.0, doc="initial parameter-noise std")
  desired_action_std: float = _field(0.2, low=0.0)
  adaption_coef: float = _field(1.01, low=1.0)
  adapt_every: int = _field(50, low=1, doc="updates between noise-scale adaptions")
  normalize_obs: bool = _field(True)


@dataclasses.dataclass(frozen=True)
class Eval:
  every: int = _field(20_000, low=1, doc="training steps between evaluations")
  episodes: int = _field(8, low=1)


@dataclasses.dataclass(frozen=True)
class Config:
  """One run: an env, an agent, a seed sweep, and the start buffer."""

  name: str = _field("default")
  env: str = _field("point_mass")
  agent: str = _field("ppo", choices=("ppo", "ddpg"))
  total_steps: int = _field(200_000, low=1)
  seed: int = _field(0)
  num_seeds: int = _field(1, low=1, doc="seeds run as one vmapped program")
  ratios: Optional[tuple] = _field(None, doc="optional sweep over starts.ratio, vmapped with the seeds")
  chunks_per_eval: int = _field(1, low=1)
  checkpoint_every: int = _field(1, low=0, doc="evaluations between checkpoints (0: never)")
  num_devices: Optional[int] = _field(None, low=1, doc="devices to use (null: all visible)")
  chunk_timeout: Optional[float] = _field(
    None,
    low=1.0,
    doc="seconds a compiled chunk may take before the run stops with a report "
    "(null: 15 min for the first chunk, then max(15 min, 20 x the first chunk's time))",
  )
  parallel: str = _field(
    "runs", choices=("runs", "envs"), doc="shard the sweep's runs over devices, or each run's envs (data parallelism)"
  )
  starts: Starts = dataclasses.field(default_factory=Starts)
  ppo: PPO = dataclasses.field(default_factory=PPO)
  ddpg: DDPG = dataclasses.field(default_factory=DDPG)
  eval: Eval = dataclasses.field(default_factory=Eval)

  def __post_init__(self):
    import envs

    if self.env not in envs.NAMES:
      raise ConfigError(f"env: got {self.env!r}; allowed: {', '.join(envs.NAMES)}")
    if self.ratios is not None:
      for r in self.ratios:
        if not isinstance(r, (int, float)) or not 0.0 <= r <= 1.0:
          raise ConfigError(f"ratios: got {self.ratios!r}; allowed: a list of numbers in [0, 1]")
    if self.starts.buffer == "none" and any(r > 0 for r in (self.ratios or (self.starts.ratio,))):
      raise ConfigError("starts.ratio: a ratio > 0 needs starts.buffer 'flat' or 'episodic'")
    num_envs = getattr(self, self.agent).num_envs
    if self.starts.mode == "slots":
      key = "ratios" if self.ratios is not None else "starts.ratio"
      for r in self.ratios if self.ratios is not None else (self.starts.ratio,):
        try:
          restarts.buffered_slots(r, num_envs, envs_key=f"{self.agent}.num_envs", mode_key="starts.mode")
        except ValueError as e:
          raise ConfigError(f"{key}: {e}") from None
    if self.agent == "ppo" and (num_envs * self.ppo.unroll_length) % self.ppo.num_minibatches:
      raise ConfigError(
        f"ppo.num_minibatches: got {self.ppo.num_minibatches}; allowed: a divisor of "
        f"ppo.num_envs * ppo.unroll_length = {num_envs * self.ppo.unroll_length}"
      )


# ------------------------------------------------------------------------------------------------
def _check(path: str, f: dataclasses.Field, value):
  typ = f.type if not isinstance(f.type, str) else _resolve(f.type)
  md = f.metadata
  origin = typing.get_origin(typ)
  optional = origin is typing.Union and type(None) in typing.get_args(typ)
  if value is None:
    if optional:
      return None
    raise ConfigError(f"{path}: got null; allowed: a value of type {typ.__name__}")
  base = [a for a in typing.get_args(typ) if a is not type(None)][0] if optional else typ
  if base is bool:
    if not isinstance(value, bool):
      raise ConfigError(f"{path}: got {value!r}; allowed: true or false")
  elif base is int:
    if isinstance(value, bool) or not isinstance(value, int):
      raise ConfigError(f"{path}: got {value!r}; allowed: an integer")
  elif base is float:
    if isinstance(value, str):  # YAML 1.1 reads 1e-8 (no dot) as a string
      try:
        value = float(value)
      except ValueError:
        pass
    if isinstance(value, bool) or not isinstance(value, (int, float)):
      raise ConfigError(f"{path}: got {value!r}; allowed: a number")
    value = float(value)
  elif base is str:
    if not isinstance(value, str):
      raise ConfigError(f"{path}: got {value!r}; allowed: a string")
  elif base is tuple:
    if not isinstance(value, (list, tuple)):
      raise ConfigError(f"{path}: got {value!r}; allowed: a list")
    value = tuple(value)
  if md.get("choices") and value not in md["choices"]:
    raise ConfigError(f"{path}: got {value!r}; allowed: {', '.join(map(str, md['choices']))}")
  if md.get("low") is not None and value < md["low"]:
    raise ConfigError(f"{path}: got {value!r}; allowed: >= {md['low']}")
  if md.get("above") is not None and not value > md["above"]:
    raise ConfigError(f"{path}: got {value!r}; allowed: > {md['above']}")
  if md.get("high") is not None and value > md["high"]:
    raise ConfigError(f"{path}: got {value!r}; allowed: <= {md['high']}")
  return value


def _resolve(name: str):
  return eval(name, {**globals(), **typing.__dict__, "Optional": Optional})  # annotations are postponed


def _build(cls, data: dict, prefix: str = ""):
  if not isinstance(data, dict):
    raise ConfigError(f"{prefix.rstrip('.') or 'config'}: got {data!r}; allowed: a mapping")
  fields = {f.name: f for f in dataclasses.fields(cls)}
  unknown = sorted(set(data) - set(fields))
  if unknown:
    raise ConfigError(f"{prefix}{unknown[0]}: unknown key; allowed: {', '.join(sorted(fields))}")
  kwargs = {}
  for name, value in data.items():
    f = fields[name]
    typ = f.type if not isinstance(f.type, str) else _resolve(f.type)
    if dataclasses.is_dataclass(typ):
      kwargs[name] = _build(typ, value, f"{prefix}{name}.")
    else:
      kwargs[name] = _check(prefix + name, f, value)
  return cls(**kwargs)


def _set(tree: dict, dotted: str, value):
  keys = dotted.split(".")
  node = tree
  for k in keys[:-1]:
    node = node.setdefault(k, {})
    if not isinstance(node, dict):
      raise ConfigError(f"{dotted}: {k} is not a section")
  node[keys[-1]] = value


def load(path: Optional[str] = None, overrides: tuple = ()) -> Config:
  """Config from a YAML file (or the defaults) with `key=value` overrides (`starts.ratio=0.2`)."""
  data: dict = {}
  if path:
    with open(path) as f:
      data = yaml.safe_load(f) or {}
  for item in overrides:
    if "=" not in item:
      raise ConfigError(f"override {item!r}: allowed form is key=value, e.g. starts.ratio=0.2")
    key, raw = item.split("=", 1)
    _set(data, key.strip(), yaml.safe_load(raw))
  return _build(Config, data)


def to_dict(cfg) -> dict:
  return dataclasses.asdict(cfg)
