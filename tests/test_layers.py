"""The layering of docs/design.md's picture holds: every module of `mjx_starts` is on a layer, and imports
only modules of its own layer or below (an agent module the runner imports by name is not an import)."""

import ast
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PACKAGE = ROOT / "mjx_starts"


def _layers() -> dict:
  """{module: layer} from the picture after "Layers, bottom up" in docs/design.md."""
  text = (ROOT / "docs" / "design.md").read_text()
  block = text[text.index("Layers, bottom up") :].split("```")[1]
  layers, layer = {}, None
  for line in block.strip("\n").splitlines():
    m = re.match(r"^(\d+)?\s*(.*)$", line)
    if m.group(1) is not None:
      layer = int(m.group(1))
    names = re.split(r"\s{2,}", m.group(2).strip())[0] if m.group(2).strip() else ""
    if line.startswith(" " * 10):  # a description's continuation
      continue
    for name in filter(None, (n.strip() for n in names.split(","))):
      layers[name] = layer
  return layers


def _imports(path: Path) -> set:
  """The `mjx_starts` modules `path` imports (top-level names: rules.flat is rules)."""
  out = set()
  for node in ast.walk(ast.parse(path.read_text())):
    if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("mjx_starts"):
      if node.module == "mjx_starts":
        out |= {a.name for a in node.names if not a.name.startswith("__")}
      else:
        out.add(node.module.split(".")[1])
    elif isinstance(node, ast.Import):
      out |= {a.name.split(".")[1] for a in node.names if a.name.startswith("mjx_starts.")}
  return out


def test_every_module_is_on_a_layer_and_imports_nothing_above_it():
  layers = _layers()
  modules = {p.relative_to(PACKAGE).parts[0].removesuffix(".py"): p for p in PACKAGE.rglob("*.py")}
  modules.pop("__init__")
  missing = sorted(set(modules) - set(layers))
  assert not missing, f"not in docs/design.md's layers: {missing}"
  bad = []
  for name, path in sorted(modules.items()):
    for imported in sorted(_imports(path) - {name}):
      if layers[imported] > layers[name]:
        bad.append(f"{path.relative_to(ROOT)} (layer {layers[name]}) imports {imported} (layer {layers[imported]})")
  assert not bad, bad


MAX_FUNCTION_LINES = 60  # every function and method of mjx_starts, `def` line to last line
MAX_CLASS_LINES = {"Restarter": 120}


def _long(path: Path, root: Path = ROOT) -> list:
  """'<file from root>:<line> <name> (<n> lines, ...)' for each function over MAX_FUNCTION_LINES and each
  class of MAX_CLASS_LINES over its limit in `path`."""
  out = []
  for node in ast.walk(ast.parse(path.read_text())):
    is_function = isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef))
    limit = MAX_FUNCTION_LINES if is_function else MAX_CLASS_LINES.get(getattr(node, "name", None))
    if limit is None or not (is_function or isinstance(node, ast.ClassDef)):
      continue
    lines = node.end_lineno - node.lineno + 1
    if lines > limit:
      out.append(f"{path.relative_to(root)}:{node.lineno} {node.name} ({lines} lines, at most {limit})")
  return out


def test_no_function_of_the_library_is_longer_than_60_lines_and_restarter_than_120():
  assert not (too_long := [hit for p in sorted(PACKAGE.rglob("*.py")) for hit in _long(p)]), too_long


def test_the_length_check_names_a_long_function_and_a_long_restarter(tmp_path):
  body = "\n".join(f"  x{i} = {i}" for i in range(60))
  path = tmp_path / "long.py"
  path.write_text(f"def short():\n  pass\n\n\ndef long():\n{body}\n\n\nclass Restarter:\n" + "  a = 1\n" * 120)
  assert _long(path, tmp_path) == [
    "long.py:5 long (61 lines, at most 60)",
    "long.py:68 Restarter (121 lines, at most 120)",
  ]
