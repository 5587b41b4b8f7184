"""Config validation agrees with the code it configures: choices, ranges, names, exact slot ratios."""

import dataclasses
import glob

import pytest
import yaml

import envs
from mjx_starts import buffers, config, restarts


def _choices(cls, name):
  return {f.name: f for f in dataclasses.fields(cls)}[name].metadata["choices"]


def test_offered_choices_are_the_implemented_ones():
  assert (
    _choices(restarts.Config, "admission")
    == buffers.ADMISSIONS
    == ("beats_lowest", "beats_or_ties_lowest", "free_only")
  )
  assert _choices(restarts.Config, "buffer") == restarts.BUFFERS
  assert _choices(restarts.Config, "mode") == restarts.MODES
  env = envs.make("point_mass")
  for admission in buffers.ADMISSIONS:  # every admission a config accepts builds its buffer
    cfg = config.load(None, ("starts.buffer=episodic", f"starts.admission={admission}"))
    restarter = restarts.make(cfg.starts, env, cfg.ppo.num_envs)
    assert isinstance(restarter.buffer, buffers.EpisodicBuffer) and restarter.cfg.buffer == "episodic"


@pytest.mark.parametrize(
  "overrides, message",
  [
    (
      ("starts.admission=always_replace_lowest",),
      "starts.admission: got 'always_replace_lowest'; allowed: beats_lowest, beats_or_ties_lowest, free_only",
    ),
    (("starts.eps=0",), "starts.eps: got 0.0; allowed: > 0.0"),
    (("starts.episodic_eps=0",), "starts.episodic_eps: got 0.0; allowed: > 0.0"),
    (("starts.min_fill=0",), "starts.min_fill: got 0; allowed: >= 1"),
    (("starts.buffer_horizon=10",), "starts.buffer_horizon: unknown key; allowed: "),
    (
      ("ppo.num_minibatches=7",),
      "ppo.num_minibatches: got 7; allowed: a divisor of ppo.num_envs * ppo.unroll_length = 2048",
    ),
  ],
)
def test_values_the_code_rejects_are_config_errors(overrides, message):
  with pytest.raises(config.ConfigError) as e:
    config.load(None, overrides)
  assert message in str(e.value)


def test_config_and_restarts_share_ranges_and_names():
  # The smallest values a config accepts are accepted by the buffers and the restarter, and one below is not.
  cfg = config.load(None, ("starts.buffer=flat", "starts.eps=1.0e-12", "starts.min_fill=1", "starts.horizon=1"))
  restarter = restarts.make(cfg.starts, envs.make("point_mass"), 16)
  assert (restarter.cfg.min_fill, restarter.cfg.horizon, restarter.horizon) == (1, 1, 1)
  with pytest.raises(config.ConfigError, match="starts.min_fill: got 0; allowed: >= 1"):
    restarts.Config(min_fill=0)  # the starts: section built in code is checked as from YAML
  with pytest.raises(ValueError, match="eps must be > 0"):
    buffers.flat(8, eps=0.0)
  with pytest.raises(ValueError, match="eps must be > 0"):
    buffers.episodic(2, 1, 4, eps=0.0)
  assert config.Config().starts is not None and restarter.cfg is cfg.starts  # one class for the section


@pytest.mark.parametrize(
  "overrides, message",
  [
    (
      ("ppo.num_envs=16", "starts.buffer=flat", "starts.ratio=0.1"),
      "starts.ratio: got 0.1 with ppo.num_envs = 16, i.e. 1.6 env slots, but slots mode restarts whole slots "
      "from the buffer (rounding would give 2/16 = 0.125); allowed: a multiple of 1/16 (nearest: 0.0625, 0.125), "
      "ppo.num_envs a multiple of 10 for 0.1 (nearest: 10, 20), or starts.mode 'episodes'",
    ),
    (
      ("ppo.num_envs=20", "starts.buffer=episodic", "ratios=[0.1, 0.2, 0.125]"),
      "ratios: got 0.125 with ppo.num_envs = 20",
    ),
    (
      ("agent=ddpg", "ddpg.num_envs=10", "starts.buffer=flat", "starts.ratio=0.25"),
      "starts.ratio: got 0.25 with ddpg.num_envs = 10, i.e. 2.5 env slots",
    ),
  ],
)
def test_ratio_that_slots_mode_cannot_realise_is_a_config_error(overrides, message):
  with pytest.raises(config.ConfigError) as e:
    config.load(None, overrides)
  assert message in str(e.value)


def test_exact_and_episodes_mode_ratios_load():
  cfg = config.load(None, ("ppo.num_envs=20", "starts.buffer=flat", "ratios=[0.0, 0.1, 0.2, 0.4, 0.6]"))
  assert [restarts.buffered_slots(r, 20) for r in cfg.ratios] == [0, 2, 4, 8, 12]
  config.load(None, ("ppo.num_envs=16", "starts.buffer=flat", "starts.ratio=0.1", "starts.mode=episodes"))


def test_every_shipped_config_realises_its_ratios_exactly():
  paths = sorted(glob.glob("configs/**/*.yaml", recursive=True))
  assert len(paths) > 20
  for path in paths:
    cfg = config.load(path)
    n = getattr(cfg, cfg.agent).num_envs
    for r in cfg.ratios if cfg.ratios is not None else (cfg.starts.ratio,):
      assert r * n == round(r * n), (path, r, n)


def test_paper_configs_pin_the_papers_head_and_the_demo_has_the_tanh_one():
  """The paper's PPO configs name Baselines' Gaussian head themselves (not through the default), and the
  shipped user config has the tanh-normal head measured in docs/baseline.md."""
  paths = sorted(glob.glob("configs/paper/*.yaml"))
  ppo_paths = [p for p in paths if yaml.safe_load(open(p)).get("agent") == "ppo"]
  assert len(ppo_paths) > 15
  for path in ppo_paths:
    assert yaml.safe_load(open(path))["ppo"].get("distribution") in ("gaussian", "gaussian_raw"), path
  assert config.load("configs/default.yaml").ppo.distribution == "tanh_normal"


def test_a_field_with_two_bounds_names_both_whichever_is_broken():
  for override in ("starts.ratio=1.5", "starts.ratio=-0.5"):
    with pytest.raises(config.ConfigError, match=r"starts.ratio: got -?[\d.]+; allowed: >= 0.0 and <= 1.0$"):
      config.load(None, (override,))
