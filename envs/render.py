"""Render env states with MuJoCo's renderer; ``python -m envs.render NAME`` writes a filmstrip PNG.

Offscreen GL: this module defaults to ``MUJOCO_GL=egl`` with Mesa's software path
(``EGL_PLATFORM=surfaceless``, ``LIBGL_ALWAYS_SOFTWARE=1``), which works on a headless machine with
Mesa installed (seen working on the 2-core CPU dev box); set ``MUJOCO_GL=osmesa`` or ``glfw``
yourself to override. If no GL context can be made, the command exits with a message saying so.

    python -m envs.render fetch_reach [--frames 10] [--every 5] [--seed 0] [--out fetch_reach.png]
"""

from __future__ import annotations

import argparse
import os
import sys

if not os.environ.get("MUJOCO_GL"):
  os.environ["MUJOCO_GL"] = "egl"
  os.environ.setdefault("EGL_PLATFORM", "surfaceless")
  os.environ.setdefault("LIBGL_ALWAYS_SOFTWARE", "1")
from envs import xla_cpu  # noqa: E402

xla_cpu.configure()

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import mujoco  # noqa: E402
import numpy as np  # noqa: E402
from mujoco import mjx  # noqa: E402


def frames(env, states, width: int = 320, height: int = 240, camera: str | int = "side") -> np.ndarray:
  """RGB images ``[T, height, width, 3]`` of ``states`` (a state pytree with a leading time axis)."""
  data = states.pipeline_state
  model = env.mj_model
  if isinstance(camera, str) and mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, camera) < 0:
    camera = -1
  try:
    renderer = mujoco.Renderer(model, height, width)
  except Exception as e:  # no usable OpenGL
    raise RuntimeError(
      f"envs.render: cannot create an offscreen GL context with MUJOCO_GL={os.environ.get('MUJOCO_GL')!r} "
      f"({type(e).__name__}: {e}). Install Mesa (EGL or OSMesa) or set MUJOCO_GL to a working backend."
    ) from e
  out = []
  try:
    d = mujoco.MjData(model)
    for i in range(data.qpos.shape[0]):
      one = jax.tree.map(lambda x: x[i], data)
      mjx.get_data_into(d, model, one)
      mujoco.mj_forward(model, d)
      renderer.update_scene(d, camera=camera)
      out.append(renderer.render().copy())
  finally:
    renderer.close()
  return np.stack(out)


def random_episode(env, key: jax.Array, num_steps: int):
  """States ``[num_steps + 1, ...]`` of one uniform-random episode, the reset state first."""
  k0, k1 = jax.random.split(key)
  s0 = env.reset(k0)

  def body(s, k):
    s = env.step(s, jax.random.uniform(k, (env.action_size,), minval=-1.0, maxval=1.0))
    return s, s

  _, traj = jax.jit(lambda s: jax.lax.scan(body, s, jax.random.split(k1, num_steps)))(s0)
  return jax.tree.map(lambda a, b: jnp.concatenate([a[None], b]), s0, traj)


def filmstrip(images: np.ndarray, path: str) -> None:
  """Write images ``[T, H, W, 3]`` side by side as one PNG."""
  import matplotlib.pyplot as plt

  strip = np.concatenate(list(images), axis=1)
  plt.imsave(path, strip)


def main(argv=None) -> int:
  import envs

  p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  p.add_argument("env", help="env name, e.g. fetch_reach or thrower")
  p.add_argument("--frames", type=int, default=10)
  p.add_argument(
    "--every",
    type=int,
    default=0,
    help="steps between frames (default: spread evenly up to the termination or time limit)",
  )
  p.add_argument("--seed", type=int, default=0)
  p.add_argument("--width", type=int, default=320)
  p.add_argument("--height", type=int, default=240)
  p.add_argument("--out", default=None)
  args = p.parse_args(argv)

  env = envs.make(args.env)
  length = int(getattr(env, "episode_length", 100))
  every = args.every
  states = random_episode(env, jax.random.PRNGKey(args.seed), length)
  done = np.asarray(states.done)
  end = int(np.argmax(done)) + 1 if done.any() else length + 1  # stop at the termination
  idx = np.arange(args.frames) * every if args.every else np.linspace(0, end - 1, args.frames)
  idx = np.unique(np.minimum(idx.astype(int), end - 1))
  picked = jax.tree.map(lambda x: x[idx], states)
  try:
    images = frames(env, picked, args.width, args.height, camera=getattr(env, "camera", "side"))
  except RuntimeError as e:
    print(e, file=sys.stderr)
    return 1
  out = args.out or f"{args.env}.png"
  filmstrip(images, out)
  print(f"wrote {out}: steps {idx.tolist()} of a random episode ({len(idx)} frames)")
  return 0


if __name__ == "__main__":
  sys.exit(main())
