"""No start buffer: every episode starts at an original start (the paper's baseline)."""

from mjx_starts.rules.base import Rule


class NoStarts(Rule):
  """`Rule` as it is: no buffer, nothing recorded or fed, no metrics."""
