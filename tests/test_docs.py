"""The front door: every relative link in README.md, benchmarks/README.md and docs/ resolves to a file, and
every `#anchor` to a heading of its page (GitHub's rule); the README stays about one screen per topic."""

import os
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PAGES = [ROOT / "README.md", ROOT / "benchmarks" / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]

_FENCE = re.compile(r"^```.*?^```", re.S | re.M)
_CODE = re.compile(r"`[^`\n]*`")
_COMMENT = re.compile(r"<!--.*?-->", re.S)
_LINK = re.compile(r"!?\[[^\]]*\]\(([^)\s]+)(?:\s+\"[^\"]*\")?\)")


def slugs(markdown: str) -> set[str]:
  """GitHub's anchors of a page's headings: lower case, punctuation dropped, spaces to hyphens, and a
  repeated one suffixed -1, -2, ..."""
  seen: dict[str, int] = {}
  out = set()
  for line in _FENCE.sub("", markdown).splitlines():
    m = re.match(r"#{1,6}\s+(.*?)\s*#*\s*$", line)
    if not m:
      continue
    slug = re.sub(r"[^\w\- ]", "", m.group(1).lower()).replace(" ", "-")
    n = seen.get(slug, 0)
    seen[slug] = n + 1
    out.add(slug if n == 0 else f"{slug}-{n}")
  return out


def broken_links(page: Path) -> list[str]:
  """The relative links of `page` (outside code and comments) whose file or heading does not exist."""
  text = _COMMENT.sub("", _CODE.sub("", _FENCE.sub("", page.read_text())))
  bad = []
  for target in _LINK.findall(text):
    if re.match(r"[a-z]+:", target):  # http:, https:, mailto:
      continue
    path, _, anchor = target.partition("#")
    dest = (page.parent / path).resolve() if path else page
    if not dest.exists():
      bad.append(f"{target}: no such file")
    elif anchor and dest.suffix == ".md" and anchor not in slugs(dest.read_text()):
      bad.append(f"{target}: no heading #{anchor} in {os.path.relpath(dest, ROOT)}")
  return bad


@pytest.mark.parametrize("page", PAGES, ids=[str(p.relative_to(ROOT)) for p in PAGES])
def test_every_relative_link_resolves(page):
  assert broken_links(page) == []


def test_the_checker_sees_broken_links_and_anchors(tmp_path):
  (tmp_path / "other.md").write_text("# A title: with, punctuation\n\n## Twice\n\n## Twice\n")
  page = tmp_path / "page.md"
  page.write_text(
    "[ok](other.md) [ok](other.md#a-title-with-punctuation) [ok](other.md#twice-1) [ok](#local) "
    "[web](https://example.org/x) `[code](missing.md)` <!-- [comment](missing.md) -->\n\n## Local\n\n"
    "[gone](missing.md) ![img](missing.png) [bad anchor](other.md#nowhere) [bad](#nowhere)\n"
  )
  assert broken_links(page) == [
    "missing.md: no such file",
    "missing.png: no such file",
    "other.md#nowhere: no heading #nowhere in " + os.path.relpath(tmp_path / "other.md", ROOT),
    "#nowhere: no heading #nowhere in " + os.path.relpath(page, ROOT),
  ]


def test_readme_is_about_one_screen_per_topic():
  lines = (ROOT / "README.md").read_text().splitlines()
  assert len(lines) <= 220, f"README.md has {len(lines)} lines: move evidence to a docs/ page"
