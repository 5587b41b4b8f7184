"""mjx_starts: prioritized starting states for RL over batched MuJoCo MJX (Tavakoli et al.).

Import the pieces you need: ``from mjx_starts import sum_tree, buffers, snapshot, restarts``.
"""
