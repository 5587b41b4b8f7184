"""`mjx_starts.experiments.profile`: a profile's ops counted per call, the device's stream lines read (never
its summary lines or the host's threads), and each op mapped back to its JAX source through the HLO."""

from types import SimpleNamespace as NS

import jax
import jax.numpy as jnp
import pytest

from mjx_starts.experiments import profile


def _event(name, ns, **stats):
  return NS(name=name, duration_ns=ns, stats=list(stats.items()))


def _planes():
  stream = [_event("k1", 3000, hlo_op="fusion.1", hlo_module="jit_chunk")] * 4 + [_event("memcpy", 500)] * 2
  return iter(
    [  # an iterator, as ProfileData.planes is: read once
      NS(name="/host:CPU", lines=[NS(name="python", events=[_event("PjitFunction", 10**9, hlo_op="x")])]),
      NS(
        name="/device:GPU:0",
        lines=[
          NS(name="XLA Ops", events=[_event("fusion.1", 12000, hlo_op="fusion.1")]),  # a summary of the stream
          NS(name="Stream #13(Compute)", events=stream),
        ],
      ),
    ]
  )


def test_summarize_reads_the_device_streams_only():
  s = profile.summarize(NS(planes=_planes()), calls=2, wall_s=1.0)
  assert s["events_per_call"] == 3.0
  assert s["busy_s_per_call"] == pytest.approx((4 * 3000 + 2 * 500) * 1e-9 / 2)
  assert s["wall_s_per_call"] == 0.5
  assert [(t["op"], t["events_per_call"], t["module"]) for t in s["top"]] == [
    ("fusion.1", 2.0, "jit_chunk"),
    ("memcpy", 1.0, ""),
  ]
  assert s["top"][0]["share_of_busy"] == pytest.approx(12 / 13)
  assert s["lines"] == ["/device:GPU:0 Stream #13(Compute)"]


def test_a_loops_body_runs_once_per_trip_and_maps_to_its_source():
  def body(c, _):
    return jnp.sin(c) * 1.5, None

  x = jnp.ones((64, 64))
  compiled = jax.jit(lambda x: jax.lax.scan(body, x, None, length=20)[0]).lower(x).compile()
  compiled(x).block_until_ready()
  s = profile.attach_sources(profile.device_profile(lambda: compiled(x), calls=3), compiled.as_text())
  assert s["calls"] == 3 and s["events_per_call"] > 0
  in_body = [t for t in s["top"] if "while/body" in t["source"]]
  assert in_body, s["top"]
  assert all(t["events_per_call"] == 20 for t in in_body)
  text = profile.format_summary("scan", s)
  assert text.splitlines()[0].startswith("scan: ") and "while/body" in text
