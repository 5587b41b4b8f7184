"""Reference anchor: Stable-Baselines3 DDPG / TD3 / PPO on FetchReach (the real one and ours) and InvertedPendulum.

Run in ``.venv-anchors`` (``make anchors``; mujoco 3.3.7, gymnasium-robotics 1.4.2, SB3 2.9.2, torch CPU):

  .venv-anchors/bin/python benchmarks/anchors/sb3.py --env ours --algo ddpg --seeds 0 1 2 --steps 100000 \\
      --out docs/data/anchors
  .venv-anchors/bin/python benchmarks/anchors/sb3.py --env real --algo ppo --seeds 0 1 --steps 300000
  .venv-anchors/bin/python benchmarks/anchors/sb3.py --env real --algo ddpg --seeds 0 --dry   # 2,000 steps

Envs:
- ``real``: Gymnasium-Robotics ``FetchReach-v4`` (sparse reward -1/0, the 7-DoF mocap arm, its own 50-step
  time limit). Its dict observation is fed as ``[observation (10), desired_goal (3)]`` (13 floats, the
  goal last as in ours; ``achieved_goal`` is left out: it repeats the gripper position, the first 3 of
  ``observation``). Starts may be solved (Gym does not resample the goal).
- ``ours``: ``envs/fetch_reach.py`` replayed on native MuJoCo (``our_fetch_reach.py``; same reset, step,
  reward, goal rule and observation as the MJX env, tested in ``tests/test_anchor_env.py``).
- ``pendulum``: the dense-reward check, Gymnasium's ``InvertedPendulum-v5`` (+1 per step while the pole is
  within 0.2 rad, 1,000-step limit, dt 0.04) with its action space narrowed from [-3, 3] to [-1, 1]: Brax's
  MJX ``inverted_pendulum`` (the same MJCF: gear 100, ctrlrange -3..3, timestep 0.02 x 2 frames) takes our
  agents' [-1, 1] actions as the control itself, so both cap the force at 1 x gear. Success is not defined
  (the JSON's success is NaN); the comparison is the greedy return.

Agent (the paper's DDPG settings, no HER): actor and critic 3 x 64 (ReLU, SB3's default), Adam 1e-3,
batch 256, tau 0.01, gamma 0.99, 50 gradient steps every 100 env steps, 1,000 warm-up steps of uniform
random actions (SB3's ``learning_starts``), Gaussian exploration noise sigma 0.2, replay buffer 1e6;
observations normalised by running mean/std and clipped to +-5 (``VecNormalize``, rewards not normalised);
time-limit truncations bootstrap (SB3's ``handle_timeout_termination``). ``--algo td3`` is SB3's TD3 with
the same settings (twin critics, policy delay 2, target smoothing noise 0.2). ``--algo ppo`` is SB3's PPO
at the paper's learning rate 1e-4 and SB3's defaults otherwise (one env, 2,048 steps per rollout, 10
epochs of minibatches of 64, 64 x 64 tanh networks, GAE 0.95, clip 0.2), observations normalised by
``VecNormalize`` (clip 10, SB3's default); ``--learning-starts`` does not apply.

Evaluation: every ``--eval-every`` env steps (and at step 0; ``--stop-at 0.9`` ends a seed at its first
evaluation at >= 90 %, for steps-to-90 % tables at less machine time), ``--eval-episodes`` greedy episodes
(``deterministic=True``) on a separate env whose normaliser is a copy of the training one; success = the
env's ``is_success`` at the episode's last step. One process, ``torch.set_num_threads(1)``. One JSON per
(env, algo, seed) in ``--out`` (``{env}_{algo}_seed{seed}.json``), rewritten after every evaluation:
the curve (success, return vs env steps and wall-clock), the first step at >= 90 % greedy success, the
training throughput (env steps/s, evaluation time excluded) and the raw env step rate.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
import warnings

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)

STEP_90 = 0.9


def make_env(name: str):
  """One gymnasium env: FetchReach (Box obs [13], Box action [4], 50-step truncation, ``info['is_success']``) or
  the pendulum (Box obs [4], Box action [1] in [-1, 1], 1,000-step truncation, no success)."""
  import gymnasium as gym

  if name == "ours":
    from our_fetch_reach import make_gym_env

    return make_gym_env()
  if name == "pendulum":

    class UnitForce(gym.ActionWrapper):
      """Actions in [-1, 1] passed on as the control (of Gym's [-3, 3]), as Brax's MJX env takes them."""

      def __init__(self, env):
        super().__init__(env)
        self.action_space = gym.spaces.Box(-1.0, 1.0, env.action_space.shape, np.float32)

      def action(self, action):
        return np.clip(action, -1.0, 1.0)

    return UnitForce(gym.make("InvertedPendulum-v5"))
  if name != "real":
    raise ValueError(f"--env: got {name!r}; allowed: real, ours, pendulum")
  with warnings.catch_warnings():
    warnings.simplefilter("ignore")
    import gymnasium_robotics

    gym.register_envs(gymnasium_robotics)
    env = gym.make("FetchReach-v4")

  class ObsGoal(gym.ObservationWrapper):
    """``[observation, desired_goal]`` of the dict observation."""

    def __init__(self, env):
      super().__init__(env)
      n = env.observation_space["observation"].shape[0] + env.observation_space["desired_goal"].shape[0]
      self.observation_space = gym.spaces.Box(-np.inf, np.inf, (n,), np.float32)

    def observation(self, obs):
      return np.concatenate([obs["observation"], obs["desired_goal"]]).astype(np.float32)

  return ObsGoal(env)


def raw_env_rate(name: str, steps: int = 2000) -> float:
  """Env steps/s of the bare env under uniform random actions (no agent)."""
  env = make_env(name)
  env.reset(seed=0)
  rng = np.random.default_rng(0)
  t0 = time.perf_counter()
  for _ in range(steps):
    _, _, term, trunc, _ = env.step(rng.uniform(-1, 1, env.action_space.shape).astype(np.float32))
    if term or trunc:
      env.reset()
  return steps / (time.perf_counter() - t0)


def evaluate(model, eval_env, episodes: int) -> tuple[float, float]:
  """Greedy success rate (``is_success`` at the last step) and mean return over `episodes` episodes."""
  successes, returns = [], []
  for _ in range(episodes):
    obs, done, ret = eval_env.reset(), False, 0.0
    while not done:
      action, _ = model.predict(obs, deterministic=True)
      obs, reward, dones, infos = eval_env.step(action)
      ret += float(reward[0])
      done = bool(dones[0])
    successes.append(float(infos[0].get("is_success", np.nan)))
    returns.append(ret)
  return float(np.mean(successes)), float(np.mean(returns))


def run(args, seed: int) -> dict:
  import gymnasium
  import stable_baselines3 as sb3
  import torch
  from stable_baselines3.common.callbacks import BaseCallback
  from stable_baselines3.common.noise import NormalActionNoise
  from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize, sync_envs_normalization

  torch.set_num_threads(1)
  algo = {"ddpg": sb3.DDPG, "td3": sb3.TD3, "ppo": sb3.PPO}[args.algo]
  clip_obs = 10.0 if args.algo == "ppo" else 5.0
  train_env = VecNormalize(
    DummyVecEnv([lambda: make_env(args.env)]), norm_obs=True, norm_reward=False, clip_obs=clip_obs
  )
  eval_env = VecNormalize(
    DummyVecEnv([lambda: make_env(args.env)]), training=False, norm_obs=True, norm_reward=False, clip_obs=clip_obs
  )
  train_env.seed(seed)
  eval_env.seed(10_000 + seed)
  hparams = dict(
    learning_rate=1e-3,
    buffer_size=1_000_000,
    learning_starts=args.learning_starts,
    batch_size=256,
    tau=0.01,
    gamma=0.99,
    train_freq=(100, "step"),
    gradient_steps=50,
    policy_kwargs=dict(net_arch=dict(pi=[64, 64, 64], qf=[64, 64, 64])),
  )
  n_act = train_env.action_space.shape[0]
  extra = dict(action_noise=NormalActionNoise(np.zeros(n_act), 0.2 * np.ones(n_act)))
  if args.algo == "ppo":
    hparams, extra = dict(learning_rate=1e-4, gamma=0.99), {}
  model = algo("MlpPolicy", train_env, seed=seed, device="cpu", verbose=0, **extra, **hparams)
  path = os.path.join(args.out, f"{args.env}_{args.algo}_seed{seed}.json")
  record = {
    "env": args.env,
    "real_env_id": {"real": "FetchReach-v4", "pendulum": "InvertedPendulum-v5 (actions in [-1, 1])"}.get(args.env),
    "algo": args.algo,
    "seed": seed,
    "steps": args.steps,
    "eval_every": args.eval_every,
    "eval_episodes": args.eval_episodes,
    "hparams": {
      **hparams,
      **({} if args.algo == "ppo" else {"action_noise_sigma": 0.2}),
      "obs_norm": f"VecNormalize clip {clip_obs:g}",
      "her": False,
    },
    "versions": {
      "python": platform.python_version(),
      "stable_baselines3": sb3.__version__,
      "torch": torch.__version__,
      "gymnasium": gymnasium.__version__,
      "mujoco": __import__("mujoco").__version__,
      "gymnasium_robotics": __import__("importlib.metadata").metadata.version("gymnasium-robotics"),
      "torch_threads": torch.get_num_threads(),
      "machine": platform.processor() or platform.machine(),
    },
    "evals": [],
  }
  t_start = time.perf_counter()
  eval_time = [0.0]

  def do_eval(step: int):
    t0 = time.perf_counter()
    sync_envs_normalization(train_env, eval_env)
    success, ret = evaluate(model, eval_env, args.eval_episodes)
    eval_time[0] += time.perf_counter() - t0
    wall = time.perf_counter() - t_start
    record["evals"].append(
      {"step": step, "success": success, "return": ret, "wall_s": wall, "train_wall_s": wall - eval_time[0]}
    )
    hit = next((e["step"] for e in record["evals"] if e["success"] >= STEP_90), None)
    train_s = wall - eval_time[0]
    record.update(
      first_step_90=hit,
      wall_s=wall,
      train_wall_s=train_s,
      train_steps_per_s=step / train_s if step else None,
    )
    with open(path, "w") as f:
      json.dump(record, f, indent=1)
    print(
      f"[{args.env} {args.algo} seed {seed}] step {step:>7}  greedy success {success:.2f}  return {ret:7.2f}  "
      f"wall {wall:7.1f}s  train {step / max(train_s, 1e-9):6.1f} steps/s",
      flush=True,
    )

  class EvalEvery(BaseCallback):
    def _on_step(self) -> bool:
      if self.num_timesteps % args.eval_every == 0:
        do_eval(self.num_timesteps)
        if args.stop_at is not None and record["evals"][-1]["success"] >= args.stop_at:
          record["stopped_at"] = self.num_timesteps
          return False  # SB3 ends `learn` here
      return True

  do_eval(0)
  model.learn(total_timesteps=args.steps, callback=EvalEvery())
  if "stopped_at" not in record and (not record["evals"] or record["evals"][-1]["step"] != args.steps):
    do_eval(args.steps)
  record["raw_env_steps_per_s"] = raw_env_rate(args.env)
  with open(path, "w") as f:
    json.dump(record, f, indent=1)
  print(f"wrote {path}: first >= 90 % greedy success at {record['first_step_90']}", flush=True)
  return record


def main(argv=None):
  p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
  p.add_argument("--env", choices=["real", "ours", "pendulum"], required=True)
  p.add_argument("--algo", choices=["ddpg", "td3", "ppo"], default="ddpg")
  p.add_argument("--seeds", type=int, nargs="+", default=[0])
  p.add_argument("--steps", type=int, default=100_000)
  p.add_argument("--eval-every", type=int, default=10_000)
  p.add_argument("--eval-episodes", type=int, default=20)
  p.add_argument("--learning-starts", type=int, default=1000)
  p.add_argument(
    "--stop-at",
    type=float,
    default=None,
    help="end a seed at its first evaluation with greedy success >= this (its steps to that level are known; "
    "the JSON records `stopped_at`); seeds that never get there run all --steps",
  )
  p.add_argument("--out", default="docs/data/anchors")
  p.add_argument("--dry", action="store_true", help="2,000 steps, evaluation every 1,000 (5 episodes), to /tmp")
  args = p.parse_args(argv)
  if args.dry:
    args.steps, args.eval_every, args.eval_episodes = 2000, 1000, 5
    if args.out == "docs/data/anchors":
      args.out = "/tmp/anchors_dry"
  os.makedirs(args.out, exist_ok=True)
  for seed in args.seeds:
    run(args, seed)


if __name__ == "__main__":
  main()
