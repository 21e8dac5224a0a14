"""Checks of rendered Markdown shared by the report tests: balanced HTML, links that resolve."""

from __future__ import annotations

import re
from html.parser import HTMLParser
from pathlib import Path

from markdown_it import MarkdownIt

VOID = {"br", "hr", "img", "input", "meta", "link", "area", "base", "col", "embed", "source", "track", "wbr"}


class _Balance(HTMLParser):
    """Collects every tag that is closed without being open, or left open at the end."""

    def __init__(self) -> None:
        super().__init__(convert_charrefs=True)
        self.stack: list[str] = []
        self.errors: list[str] = []
        self.links: list[str] = []

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        for name, value in attrs:
            if name in ("href", "src") and value:
                self.links.append(value)
        if tag not in VOID:
            self.stack.append(tag)

    def handle_startendtag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        self.handle_starttag(tag, attrs)
        if tag not in VOID:
            self.stack.pop()

    def handle_endtag(self, tag: str) -> None:
        if tag in VOID:
            return
        if not self.stack or self.stack[-1] != tag:
            self.errors.append(f"</{tag}> closes {self.stack[-1] if self.stack else 'nothing'}")
            if tag in self.stack:
                while self.stack.pop() != tag:
                    pass
            return
        self.stack.pop()


def render_checked(md_path: Path) -> tuple[str, list[str]]:
    """Return (HTML, unresolved links) of a Markdown file; assert its HTML is balanced, raw blocks included."""
    html = MarkdownIt("commonmark", {"html": True}).enable("table").render(md_path.read_text())
    parser = _Balance()
    parser.feed(html)
    parser.close()
    assert parser.errors == [], parser.errors
    assert parser.stack == [], f"left open: {parser.stack}"
    unresolved = []
    for link in parser.links:
        if re.match(r"^[a-z]+:", link) or link.startswith("#"):
            continue
        if not (md_path.parent / link.split("#", 1)[0]).exists():
            unresolved.append(link)
    return html, unresolved
