"""A stand-in for the `orbax` namespace on the GPU machine (see `orbax.checkpoint` beside this file)."""
