"""The tiny configs the agent and loop tests share: overrides for `config.load(None, ...)` on PointMass.

Small batches, short scans and tiny nets, since every distinct shape is one more XLA:CPU compile. A test
adds its own overrides after these (a later key wins). Pinned values in `tests/test_loop.py` depend on
PPO_FLAT, PPO_PARITY and DDPG_EPISODIC exactly as written here.
"""

# PPO with a TD-prioritized flat buffer, two chunks (tests/test_loop.py pins its exact metrics).
PPO_FLAT = (
  "env=point_mass",
  "total_steps=1024",
  "eval.every=512",
  "eval.episodes=2",
  "ppo.num_envs=4",
  "ppo.unroll_length=32",
  "ppo.num_minibatches=2",
  "ppo.update_epochs=2",
  "ppo.hidden=[8,8]",
  "starts.buffer=flat",
  "starts.ratio=0.25",
  "starts.horizon=5",
  "starts.prioritized=true",
  "starts.capacity=64",
  "starts.min_fill=8",
)
# PPO with Brax's settings (tanh-normal, GAE segments, masked truncations; test_loop pins it).
PPO_PARITY = (
  "env=point_mass",
  "total_steps=512",
  "eval.every=256",
  "eval.episodes=2",
  "ppo.num_envs=4",
  "ppo.unroll_length=16",
  "ppo.num_minibatches=2",
  "ppo.update_epochs=2",
  "ppo.policy_hidden=[8,8]",
  "ppo.value_hidden=[8]",
  "ppo.activation=swish",
  "ppo.distribution=tanh_normal",
  "ppo.obs_stats_update=before",
  "ppo.gae_segment=4",
  "ppo.truncation=mask",
  "ppo.advantage=td_lambda",
  "ppo.recompute_advantages=true",
)
# A small DDPG, two chunks of 400 steps: DDPG_EPISODIC's agent (test_ddpg's resume test adds a flat buffer).
DDPG_SMALL = (
  "env=point_mass",
  "agent=ddpg",
  "total_steps=800",
  "eval.every=400",
  "eval.episodes=2",
  "ddpg.num_envs=4",
  "ddpg.steps_per_update=10",
  "ddpg.updates_per_step=2",
  "ddpg.hidden=[8,8,8]",
  "ddpg.batch_size=16",
  "ddpg.warmup_steps=40",
  "ddpg.replay_capacity=512",
  "ddpg.adapt_every=2",
)
# DDPG with an episodic buffer, two chunks (test_loop pins it with ddpg.PARAM_NOISE_OVERRIDES).
DDPG_EPISODIC = DDPG_SMALL + (
  "starts.buffer=episodic",
  "starts.ratio=0.25",
  "starts.num_main=4",
  "starts.num_sub=2",
  "starts.min_fill=1",
)
# PPO with a TD-prioritized flat buffer that learns PointMass a little in 8,192 steps (test_ppo).
PPO = (
  "env=point_mass",
  "total_steps=8192",
  "eval.every=2048",
  "eval.episodes=4",
  "ppo.num_envs=8",
  "ppo.unroll_length=32",
  "ppo.num_minibatches=4",
  "ppo.update_epochs=2",
  "ppo.learning_rate=0.003",
  "ppo.hidden=[16,16]",
  "starts.buffer=flat",
  "starts.ratio=0.25",
  "starts.horizon=5",
  "starts.prioritized=true",
  "starts.capacity=256",
  "starts.min_fill=16",
)
# DDPG on PointMass, 8,000 steps, 32-wide nets (test_ddpg).
DDPG = (
  "env=point_mass",
  "agent=ddpg",
  "total_steps=8000",
  "eval.every=2000",
  "eval.episodes=8",
  "ddpg.num_envs=4",
  "ddpg.steps_per_update=10",
  "ddpg.updates_per_step=10",
  "ddpg.hidden=[32,32,32]",
  "ddpg.batch_size=64",
  "ddpg.warmup_steps=500",
  "ddpg.replay_capacity=10000",
)
# PPO checkpointed after every chunk, named `run` (test_checkpoint: train.py --resume).
PPO_CHECKPOINTED = (
  "env=point_mass",
  "total_steps=2048",
  "eval.every=1024",
  "eval.episodes=2",
  "ppo.num_envs=8",
  "ppo.unroll_length=16",
  "ppo.num_minibatches=2",
  "ppo.update_epochs=1",
  "ppo.hidden=[8]",
  "starts.buffer=flat",
  "starts.ratio=0.25",
  "starts.capacity=64",
  "starts.min_fill=8",
  "checkpoint_every=1",
  "name=run",
)
