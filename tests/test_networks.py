"""Network initialisation: our LAPACK-free orthogonal initialiser equals flax's QR-based one."""

import flax.linen as nn
import jax
import numpy as np
import pytest

from mjx_starts.networks import orthogonal


@pytest.mark.parametrize("shape", [(6, 64), (64, 64), (64, 2), (3, 4, 5)])
def test_orthogonal_equals_flax_orthogonal(shape):
  key = jax.random.PRNGKey(3)
  ours = np.asarray(orthogonal(1.4)(key, shape))
  flax = np.asarray(nn.initializers.orthogonal(1.4)(key, shape))
  np.testing.assert_allclose(ours, flax, atol=2e-5)
  w = ours.reshape(-1, shape[-1])
  gram = w.T @ w if w.shape[0] >= w.shape[1] else w @ w.T
  np.testing.assert_allclose(gram, 1.4**2 * np.eye(len(gram)), atol=1e-5)


def test_orthogonal_has_no_lapack_call_under_vmap():
  f = jax.vmap(lambda k: orthogonal()(k, (64, 64)))
  hlo = jax.jit(f).lower(jax.random.split(jax.random.PRNGKey(0), 2)).as_text()
  assert "lapack" not in hlo and "custom_call" not in hlo
  assert (
    "lapack_sgeqrf"
    in jax.jit(jax.vmap(lambda k: nn.initializers.orthogonal()(k, (64, 64))))
    .lower(jax.random.split(jax.random.PRNGKey(0), 2))
    .as_text()
  )
