"""Settings schemas: one frozen dataclass per config section, checked on construction by one `check`.

A section declares its fields with `field` (default, allowed choices, bounds, doc) next to the code
it configures, and calls ``check(self, "section")`` in its ``__post_init__``: every value is checked
against its annotated type (read with `typing.get_type_hints`) and its bounds, whether the section
comes from YAML (`mjx_starts.config.load`) or is built in library code. Errors are `ConfigError`s
naming the dotted key and what is allowed, e.g. ``starts.eps: got 0.0; allowed: > 0.0``.

Pure Python (no JAX), so every module may import it.
"""

from __future__ import annotations

import dataclasses
import typing
from typing import Any, Optional


class ConfigError(ValueError):
  """A bad configuration value; the message names the key and the allowed values."""


def field(default, *, choices=None, low=None, above=None, high=None, doc: str = ""):
  """A section field; `low` / `high` are inclusive bounds, `above` an exclusive lower bound."""
  return dataclasses.field(default=default, metadata=dict(choices=choices, low=low, above=above, high=high, doc=doc))


def violation(value, *, choices=None, low=None, above=None, high=None) -> Optional[str]:
  """What is allowed (``"> 0.0"``, ``">= 0.0 and <= 1.0"``, ``"a, b"``) when `value` breaks the choices or
  bounds, else None; a field with a lower and an upper bound names both, whichever is broken."""
  if choices and value not in choices:
    return ", ".join(map(str, choices))
  ok = (low is None or value >= low) and (above is None or value > above) and (high is None or value <= high)
  if ok:  # a NaN breaks every bound
    return None
  return " and ".join(f"{op} {b}" for b, op in ((low, ">="), (above, ">"), (high, "<=")) if b is not None)


def _coerce(key: str, typ, value):
  """`value` checked against the type `typ` (bool, int, float, str, tuple or a section dataclass) and
  converted where YAML gives another form of it (an int or numeric string for a float, a list for a
  tuple)."""
  origin = typing.get_origin(typ)
  if origin is typing.Union and type(None) in typing.get_args(typ):
    if value is None:
      return None
    typ = [a for a in typing.get_args(typ) if a is not type(None)][0]
  if value is None:
    raise ConfigError(f"{key}: got null; allowed: a value of type {getattr(typ, '__name__', typ)}")
  if typ is bool:
    if not isinstance(value, bool):
      raise ConfigError(f"{key}: got {value!r}; allowed: true or false")
  elif typ is int:
    if isinstance(value, bool) or not isinstance(value, int):
      raise ConfigError(f"{key}: got {value!r}; allowed: an integer")
  elif typ is float:
    if isinstance(value, str):  # YAML 1.1 reads 1e-8 (no dot) as a string
      try:
        value = float(value)
      except ValueError:
        pass
    if isinstance(value, bool) or not isinstance(value, (int, float)):
      raise ConfigError(f"{key}: got {value!r}; allowed: a number")
    value = float(value)
  elif typ is str:
    if not isinstance(value, str):
      raise ConfigError(f"{key}: got {value!r}; allowed: a string")
  elif typ is tuple:
    if not isinstance(value, (list, tuple)):
      raise ConfigError(f"{key}: got {value!r}; allowed: a list")
    value = tuple(value)
  elif dataclasses.is_dataclass(typ) and not isinstance(value, typ):
    raise ConfigError(f"{key}: got {value!r}; allowed: a mapping of {typ.__name__} settings")
  return value


def check(instance: Any, section: str = "") -> None:
  """Check every field of the dataclass `instance` (section `section` of a config, "" for the top
  level) against its type and metadata; normalises values in place (frozen dataclasses included).

  Raises:
    ConfigError: ``"<section>.<field>: got <value>; allowed: <what>"`` for the first bad field.
  """
  hints = typing.get_type_hints(type(instance))
  prefix = f"{section}." if section else ""
  for f in dataclasses.fields(instance):
    key = prefix + f.name
    value = _coerce(key, hints[f.name], getattr(instance, f.name))
    if value is not None:
      md = f.metadata
      allowed = violation(
        value, choices=md.get("choices"), low=md.get("low"), above=md.get("above"), high=md.get("high")
      )
      if allowed is not None:
        raise ConfigError(f"{key}: got {value!r}; allowed: {allowed}")
    object.__setattr__(instance, f.name, value)


def sections(cls) -> dict[str, type]:
  """The fields of the dataclass `cls` that are sections themselves: {name: section class}."""
  hints = typing.get_type_hints(cls)
  return {f.name: hints[f.name] for f in dataclasses.fields(cls) if dataclasses.is_dataclass(hints[f.name])}
