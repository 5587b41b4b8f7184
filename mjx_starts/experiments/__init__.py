"""The experiments on top of the library: the paper's figures (`reproduce`), the end-of-run table
(`summary`) and the timing rule of the benchmarks (`timing`).

Nothing in the library imports this package; it imports the library. Its data comes with it as package
data: the paper's configs (`paper/`, the repo's `configs/paper/`) and the reference curves the figures
draw (`anchors/`, SB3's runs in the repo's `docs/data/anchors/`), found with `importlib.resources`, so a
wheel carries what `python -m mjx_starts.reproduce` reads.
"""
