"""`python -m mjx_starts.reproduce fig2|fig3|...`: the paper figures' command under the name the README and
docs use. The code is `mjx_starts.experiments.reproduce`; importing this module gives that module itself
(the same object, so every name and patch is shared), and running it runs its `main`."""

import sys

from mjx_starts.experiments import reproduce as _reproduce

if __name__ == "__main__":
  _reproduce.main(sys.argv[1:])
else:
  sys.modules[__name__] = _reproduce
