"""Run configuration: nested frozen dataclasses, loaded from YAML plus `key=value` overrides.

Each section is a schema (`mjx_starts.schema`) that checks itself on construction: `starts:` is
`restarts.Config`, beside the restarts it configures; `ppo:`, `ddpg:` and `eval:` are here. The loader
only maps keys to those sections, so an unknown key, a wrong type or an out-of-range value raises one
`ConfigError` naming the dotted key and what is allowed, before anything is traced.
"""

from __future__ import annotations

import dataclasses
from typing import Optional

import yaml

from mjx_starts import agents, distributions, restarts, rules, schema

ConfigError = schema.ConfigError
field = schema.field


@dataclasses.dataclass(frozen=True)
class PPO:
  """PPO hyperparameters (paper 5; OpenAI Baselines defaults where the paper is silent).

  The defaults stay the paper's PPO, whose head is Baselines' clipped Gaussian with a free
  state-independent log-std (``distribution: gaussian``; the paper's configs pin it). The shipped
  user config (`configs/default.yaml`: the demo and the dial's PointMass) sets ``distribution:
  tanh_normal`` and ``entropy_coef: 0.05`` instead, which explores a sparse goal as well as Brax's PPO
  does where the Gaussian head fails (docs/baseline.md).
  """

  num_envs: int = field(16, low=1)
  unroll_length: int = field(128, low=1, doc="steps per env per update")
  num_minibatches: int = field(32, low=1)
  update_epochs: int = field(10, low=1)
  learning_rate: float = field(1e-4, low=0.0)
  gamma: float = field(0.99, low=0.0, high=1.0)
  gae_lambda: float = field(0.95, low=0.0, high=1.0)
  clip_eps: float = field(0.2, low=0.0)
  entropy_coef: float = field(0.0, low=0.0)
  value_coef: float = field(0.5, low=0.0)
  max_grad_norm: Optional[float] = field(0.5, low=0.0, doc="clip gradients to this global norm (null: no clipping)")
  adam_eps: float = field(1e-5, low=0.0)
  hidden: tuple = field((64, 64), doc="hidden layers of the policy and value nets, unless set apart below")
  policy_hidden: Optional[tuple] = field(None, doc="policy MLP hidden layers (null: hidden)")
  value_hidden: Optional[tuple] = field(None, doc="value MLP hidden layers (null: hidden)")
  activation: str = field("tanh", choices=("tanh", "swish", "relu"))
  kernel_init: str = field("orthogonal", choices=("orthogonal", "lecun_uniform"))
  distribution: str = field(
    "gaussian",
    choices=distributions.NAMES,
    doc="gaussian: clipped normal, free state-independent log-std; gaussian_raw: the same, the env gets "
    "the unclipped action (Baselines; an action cost sees it); "
    "tanh_normal: tanh-squashed normal, scale softplus(net) + 0.001 (Brax)",
  )
  init_log_std: float = field(0.0, doc="gaussian and gaussian_raw only")
  normalize_obs: bool = field(True)
  obs_clip: float = field(10.0, above=0.0, doc="normalised observations clipped to +-obs_clip (Baselines; Brax: none)")
  obs_stats_update: str = field(
    "after",
    choices=("after", "before"),
    doc="fold a rollout's observations into the statistics after the update, or before it (Brax)",
  )
  reward_scaling: float = field(1.0, low=0.0)
  normalize_advantage: bool = field(True, doc="per minibatch")
  gae_segment: Optional[int] = field(
    None,
    low=1,
    doc="GAE over segments of this many steps, each "
    "bootstrapped at its end (null: the whole unroll; Brax: its unroll_length)",
  )
  truncation: str = field(
    "bootstrap",
    choices=("bootstrap", "mask"),
    doc="bootstrap: a truncated step's TD target uses V(true final obs); mask: its TD error is zeroed (Brax)",
  )
  advantage: str = field(
    "gae", choices=("gae", "td_lambda"), doc="gae: GAE(lambda); td_lambda: r + gamma * G_lambda(s') - V(s) (Brax)"
  )
  recompute_advantages: bool = field(
    False,
    doc="recompute advantages and targets with the current value "
    "net in every minibatch, minibatches of whole segments (Brax)",
  )
  deterministic_eval: bool = field(True, doc="evaluate with the mean action (false: sample)")
  value_clip: bool = field(
    False,
    doc="clip the value loss around the rollout's value by clip_eps, as Baselines' ppo2: "
    "0.5 * max((V - R)^2, (V_old + clip(V - V_old, +-clip_eps) - R)^2)",
  )

  def __post_init__(self):
    schema.check(self, "ppo")
    if self.gae_segment is not None and self.unroll_length % self.gae_segment:
      raise ConfigError(
        f"ppo.gae_segment: got {self.gae_segment}; allowed: a divisor of ppo.unroll_length ({self.unroll_length})"
      )
    for name in ("hidden", "policy_hidden", "value_hidden"):
      v = getattr(self, name)
      if v is not None and not all(isinstance(h, int) and not isinstance(h, bool) and h >= 1 for h in v):
        raise ConfigError(f"ppo.{name}: got {list(v)!r}; allowed: a list of positive integers")
    seg = self.unroll_length if self.gae_segment is None else self.gae_segment
    if self.recompute_advantages:  # minibatches of whole segments
      units, what = self.num_envs * (self.unroll_length // seg), "ppo.num_envs * ppo.unroll_length / ppo.gae_segment"
    else:
      units, what = self.num_envs * self.unroll_length, "ppo.num_envs * ppo.unroll_length"
    if units % self.num_minibatches:
      raise ConfigError(f"ppo.num_minibatches: got {self.num_minibatches}; allowed: a divisor of {what} = {units}")


@dataclasses.dataclass(frozen=True)
class DDPG:
  """DDPG hyperparameters (paper 5.1; OpenAI Baselines' DDPG where the paper is silent).

  The defaults of the exploration and conditioning fields below are what made DDPG learn the sparse
  FetchReach, measured against Stable-Baselines3 (README, "DDPG"; `benchmarks/README.md`, "DDPG
  ablation"): Gaussian action noise after a uniform-random warm-up, PyTorch's fan-in initialisation,
  no layer norm, observations clipped to +-5, and Baselines' HER action penalty. OpenAI Baselines'
  DDPG as the paper ran it is ``exploration: param, layer_norm: both, kernel_init: glorot_uniform,
  out_init: uniform, critic_l2: 0.01, obs_std_floor: 0.1, time_limit: terminal, action_l2: 0,
  warmup_random: false`` (it did not learn FetchReach here in 64k steps, 0/3 seeds).

  TD3's three changes are on by default (twin critics, target smoothing 0.2 clipped to 0.5, the actor and
  targets stepping every 2nd gradient step; `mjx_starts.ddpg.TD3_OFF` turns them off), and with a
  reward range given, ``clip_target: reward_range`` keeps the critic's targets within what the rewards
  allow (the FetchReach configs: [-1, 0], so [-100, 0]): docs/ddpg.md measures them on fresh seeds. The
  FetchReach configs of Figure 2 also put the action at the critic's input (``critic_action_layer: 0``,
  SB3's critic; faster to 90 % there than at the second layer, docs/ddpg.md); the default stays 1 (paper 5.1).
  """

  num_envs: int = field(1, low=1)
  steps_per_update: int = field(1, low=1, doc="env steps per env between gradient steps")
  updates_per_step: int = field(1, low=1)
  batch_size: int = field(256, low=1)
  replay_capacity: int = field(1_000_000, low=1)
  origin_share: float = field(
    0.0,
    doc="replay by origin: at least this share of each batch from transitions of episodes begun at an "
    "original start, the rest from buffered ones (0: the uniform replay)",
  )
  warmup_steps: int = field(1_000, low=0, doc="training steps before the first update")
  actor_lr: float = field(1e-3, low=0.0)
  critic_lr: float = field(1e-3, low=0.0)
  gamma: float = field(0.99, low=0.0, high=1.0)
  polyak: float = field(0.99, low=0.0, high=1.0)
  hidden: tuple = field((64, 64, 64))
  param_noise_std: float = field(0.2, low=0.0, doc="initial parameter-noise std")
  desired_action_std: float = field(0.2, low=0.0)
  adaption_coef: float = field(1.01, low=1.0)
  adapt_every: int = field(50, low=1, doc="updates between noise-scale adaptions")
  normalize_obs: bool = field(True)
  exploration: str = field(
    "gaussian", choices=("gaussian", "param"), doc="Gaussian action noise, or adaptive parameter noise (Baselines)"
  )
  action_noise_std: float = field(0.2, low=0.0, doc="std of the Gaussian action noise (exploration: gaussian)")
  warmup_random: bool = field(True, doc="act uniformly at random for the first warmup_steps (as SB3)")
  layer_norm: str = field("none", choices=("none", "actor", "both"), doc="layer norm in the hidden layers of")
  out_init: str = field(
    "default",
    choices=("default", "uniform"),
    doc="output layers: as kernel_init (orthogonal: gain 0.01 actor, 1 critic), or U(+-3e-3)",
  )
  kernel_init: str = field(
    "fan_in_uniform",
    choices=("fan_in_uniform", "orthogonal", "glorot_uniform"),
    doc="hidden layers: orthogonal gain sqrt 2, PyTorch's default (SB3), or TensorFlow's (Baselines)",
  )
  critic_action_layer: int = field(1, low=0, high=1, doc="the action enters the critic at layer 1 (paper) or 0 (SB3)")
  action_l2: float = field(1.0, low=0.0, doc="actor loss + action_l2 * mean(mu^2) (Baselines' HER: 1.0)")
  critic_l2: float = field(0.0, low=0.0, doc="L2 penalty on the critic's hidden kernels (Baselines: 1e-2)")
  obs_clip: float = field(5.0, above=0.0, doc="normalised observations clipped to +-obs_clip")
  obs_std_floor: float = field(0.0, low=0.0, doc="0: std sqrt(var + 1e-8); > 0: max(std, floor) (Baselines 0.1)")
  time_limit: str = field(
    "bootstrap", choices=("bootstrap", "terminal"), doc="at a truncation: bootstrap from s', or cut as terminal"
  )
  clip_target: str = field(
    "none",
    choices=("none", "reward_range"),
    doc="reward_range: clip the critic's target to the values rewards in ddpg.reward_range allow, "
    "[min(low, 0), max(high, 0)] / (1 - gamma) (Baselines' HER clip_return; FetchReach: [-100, 0])",
  )
  reward_range: Optional[tuple] = field(
    None, doc="[low, high] of the env's per-step reward (FetchReach: [-1, 0]); needed by clip_target: reward_range"
  )
  twin_critics: bool = field(True, doc="two critics, the target from the smaller target critic (TD3)")
  target_noise: float = field(0.2, low=0.0, doc="std of the noise on the target's action (TD3's smoothing; 0: none)")
  target_noise_clip: float = field(0.5, low=0.0, doc="the target's action noise clipped to +-this (TD3: 0.5)")
  policy_delay: int = field(
    2,
    low=1,
    doc="the actor and the targets step with every policy_delay-th gradient step (TD3: 2); "
    "cheapest when it divides updates_per_step",
  )

  def __post_init__(self):
    schema.check(self, "ddpg")
    if not 0.0 <= self.origin_share <= 1.0:
      raise ConfigError(
        f"ddpg.origin_share: got {self.origin_share!r}; allowed: a number in [0, 1] (the least share of each "
        "replay batch from original-start transitions; 0: the uniform replay)"
      )
    r = self.reward_range
    if r is not None and not (
      len(r) == 2 and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in r) and r[0] <= r[1]
    ):
      raise ConfigError(f"ddpg.reward_range: got {list(r)!r}; allowed: [low, high], two numbers with low <= high")
    if self.clip_target == "reward_range" and r is None:
      raise ConfigError(
        "ddpg.reward_range: got null with ddpg.clip_target reward_range; allowed: [low, high] of the env's "
        "per-step reward (FetchReach: [-1, 0])"
      )
    if self.clip_target == "reward_range" and self.gamma >= 1.0:
      raise ConfigError(
        "ddpg.gamma: got 1.0 with ddpg.clip_target reward_range; allowed: < 1 (the bounds are r / (1 - gamma))"
      )


@dataclasses.dataclass(frozen=True)
class Eval:
  """Evaluation schedule: always from the original starts."""

  every: int = field(20_000, low=1, doc="training steps between evaluations")
  episodes: int = field(8, low=1)

  def __post_init__(self):
    schema.check(self, "eval")


@dataclasses.dataclass(frozen=True)
class Config:
  """One run: an env, an agent, a seed sweep, and the start buffer."""

  name: str = field("default")
  env: str = field("point_mass")
  agent: str = field("ppo", choices=agents.AGENTS, doc="the agent (mjx_starts.agents)")
  total_steps: int = field(200_000, low=1)
  seed: int = field(0)
  num_seeds: int = field(1, low=1, doc="seeds run as one vmapped program")
  ratios: Optional[tuple] = field(None, doc="optional sweep over starts.ratio, vmapped with the seeds")
  chunks_per_eval: int = field(1, low=1)
  checkpoint_every: int = field(1, low=0, doc="evaluations between checkpoints (0: never)")
  num_devices: Optional[int] = field(
    None,
    low=1,
    doc="devices to split over (null: the most visible ones that divide the split axis; a CPU has one per core)",
  )
  chunk_timeout: Optional[float] = field(
    None,
    low=1.0,
    doc="seconds a compiled chunk may take before the run stops with a report "
    "(null: 15 min for the first chunk, then max(15 min, 20 x the first chunk's time))",
  )
  parallel: str = field(
    "runs", choices=("runs", "envs"), doc="shard the sweep's runs over devices, or each run's envs (data parallelism)"
  )
  starts: restarts.Config = dataclasses.field(default_factory=restarts.Config)
  ppo: PPO = dataclasses.field(default_factory=PPO)
  ddpg: DDPG = dataclasses.field(default_factory=DDPG)
  eval: Eval = dataclasses.field(default_factory=Eval)

  def __post_init__(self):
    import envs

    schema.check(self, "")
    if self.env not in envs.NAMES:
      raise ConfigError(f"env: got {self.env!r}; allowed: {', '.join(envs.NAMES)}")
    if self.ratios is not None:
      for r in self.ratios:
        if not isinstance(r, (int, float)) or not 0.0 <= r <= 1.0:
          raise ConfigError(f"ratios: got {self.ratios!r}; allowed: a list of numbers in [0, 1]")
    if not rules.get(self.starts.buffer).has_buffer and any(r > 0 for r in (self.ratios or (self.starts.ratio,))):
      buffered = " or ".join(repr(name) for name, rule in rules.RULES.items() if rule.has_buffer)
      raise ConfigError(f"starts.ratio: a ratio > 0 needs starts.buffer {buffered}")
    num_envs = agents.num_envs(self)
    if self.starts.mode == "slots":
      key = "ratios" if self.ratios is not None else "starts.ratio"
      for r in self.ratios if self.ratios is not None else (self.starts.ratio,):
        try:
          restarts.buffered_slots(r, num_envs, envs_key=f"{self.agent}.num_envs", mode_key="starts.mode")
        except ValueError as e:
          raise ConfigError(f"{key}: {e}") from None


# ------------------------------------------------------------------------------------------------
def _build(cls, data: dict, prefix: str = ""):
  """`cls` from the mapping `data`: keys are mapped to its fields and nested sections built from
  sub-mappings; the values are checked by the sections themselves (`schema.check`)."""
  if not isinstance(data, dict):
    raise ConfigError(f"{prefix.rstrip('.') or 'config'}: got {data!r}; allowed: a mapping")
  names = {f.name for f in dataclasses.fields(cls)}
  unknown = sorted(set(data) - names)
  if unknown:
    raise ConfigError(f"{prefix}{unknown[0]}: unknown key; allowed: {', '.join(sorted(names))}")
  sections = schema.sections(cls)
  kwargs = {
    name: _build(sections[name], value, f"{prefix}{name}.") if name in sections else value
    for name, value in data.items()
  }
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
