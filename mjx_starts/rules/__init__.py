"""Start rules: one file per start-buffer kind, behind the small interface of `rules.base.Rule`.

`RULES` maps the config's ``starts.buffer`` name to the rule's class; the config's allowed values are this
mapping's keys. A new rule is a file with a `Rule` subclass and one line here (or, from outside the
package, ``rules.RULES["name"] = MyRule`` before the config is built).
"""

from mjx_starts.rules.base import Rule
from mjx_starts.rules.episodic import EpisodicStarts
from mjx_starts.rules.flat import FlatStarts
from mjx_starts.rules.learnability import LearnabilityStarts
from mjx_starts.rules.none import NoStarts
from mjx_starts.rules.novelty import NoveltyStarts

RULES = {
  "none": NoStarts,
  "flat": FlatStarts,
  "episodic": EpisodicStarts,
  "learnability": LearnabilityStarts,
  "novelty": NoveltyStarts,
}

__all__ = ["RULES", "Rule", "NoStarts", "FlatStarts", "EpisodicStarts", "LearnabilityStarts", "NoveltyStarts", "get"]


def get(name: str) -> type:
  """The rule class registered as `name`; a `ValueError` naming the allowed ones otherwise."""
  if name not in RULES:
    raise ValueError(f"starts.buffer: got {name!r}; allowed: {', '.join(RULES)}")
  return RULES[name]
