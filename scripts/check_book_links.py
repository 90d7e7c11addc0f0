#!/usr/bin/env python3
"""Checks the internal links of the built book and of Markdown files (stdlib only).

Usage: check_book_links.py BOOK_DIR [FILE.md ...]
       check_book_links.py --self-test

BOOK_DIR is the output of `mdbook build docs` (docs/book): every `href` and `src` of every page
must name a file of the book, and every `#fragment` an `id` (or `name`) of the page it points
to. Each FILE.md (README.md) is read as GitHub renders it: every relative link `[text](path)`
and image `![alt](path)` must name a file of the repository, and a `#fragment` into a Markdown
file one of its headings (GitHub's anchors). Links with a scheme (https:, mailto:) are
external: counted, not checked. Exit 1 on a broken link, with one line per broken link;
`--self-test` checks that broken links and anchors are caught.
"""
import contextlib
import html.parser
import io
import os
import re
import sys
import tempfile
import urllib.parse

# Pages mdBook writes with absolute links meant for a web server, not for reading from disk.
SKIP_PAGES = {"404.html"}


class Page(html.parser.HTMLParser):
    """The links and the anchors (ids, names) of one HTML page."""

    def __init__(self):
        super().__init__(convert_charrefs=True)
        self.links, self.anchors = [], set()

    def handle_starttag(self, tag, attrs):
        attrs = dict(attrs)
        for key in ("id", "name") if tag != "meta" else ():
            if attrs.get(key):
                self.anchors.add(attrs[key])
        for key in ("href", "src"):
            if attrs.get(key) is not None and tag not in ("base",):
                self.links.append(attrs[key])


def is_external(link):
    return bool(urllib.parse.urlsplit(link).scheme) or link.startswith("//")


def parse_page(path, cache):
    if path not in cache:
        page = Page()
        with open(path, encoding="utf-8") as fh:
            page.feed(fh.read())
        cache[path] = page
    return cache[path]


def check_book(book):
    """(broken links, internal links checked, external links) of the built book."""
    broken, checked, external, cache = [], 0, 0, {}
    for root, _, files in os.walk(book):
        for name in sorted(files):
            if not name.endswith(".html") or name in SKIP_PAGES:
                continue
            page_path = os.path.join(root, name)
            for link in parse_page(page_path, cache).links:
                if is_external(link):
                    external += 1
                    continue
                parts = urllib.parse.urlsplit(link)
                target = page_path
                if parts.path:
                    target = os.path.normpath(
                        os.path.join(root, urllib.parse.unquote(parts.path)))
                    if os.path.isdir(target):
                        target = os.path.join(target, "index.html")
                checked += 1
                where = os.path.relpath(page_path, book)
                if not os.path.isfile(target):
                    broken.append(f"{where}: {link}: no file {os.path.relpath(target, book)}")
                    continue
                fragment = urllib.parse.unquote(parts.fragment)
                if fragment and target.endswith(".html"):
                    if fragment not in parse_page(target, cache).anchors:
                        broken.append(f"{where}: {link}: no anchor #{fragment}")
    return broken, checked, external


def github_anchor(heading):
    """GitHub's anchor of a Markdown heading: lower case, punctuation dropped, spaces to '-'."""
    text = re.sub(r"<[^>]+>", "", heading.strip()).lower()
    text = re.sub(r"[^\w\- ]", "", text)
    return text.replace(" ", "-")


def markdown_anchors(path):
    anchors, seen, fenced = set(), {}, False
    with open(path, encoding="utf-8") as fh:
        for line in fh:
            if line.lstrip().startswith(("```", "~~~")):
                fenced = not fenced
            match = None if fenced else re.match(r"#{1,6}\s+(.*?)\s*#*\s*$", line)
            if match:
                base = github_anchor(match.group(1))
                n = seen.get(base, 0)
                seen[base] = n + 1
                anchors.add(base if n == 0 else f"{base}-{n}")
    return anchors


# [text](target "title") and ![alt](target); code spans and fenced blocks are skipped.
LINK = re.compile(r"!?\[(?:[^\]\[]|\[[^\]]*\])*\]\(\s*<?([^)\s>]+)>?(?:\s+\"[^\"]*\")?\s*\)")


def check_markdown(path):
    """(broken links, internal links checked, external links) of one Markdown file."""
    broken, checked, external = [], 0, 0
    base = os.path.dirname(os.path.abspath(path))
    fenced = False
    with open(path, encoding="utf-8") as fh:
        lines = fh.readlines()
    for number, line in enumerate(lines, 1):
        if line.lstrip().startswith(("```", "~~~")):
            fenced = not fenced
            continue
        if fenced:
            continue
        for link in LINK.findall(re.sub(r"`[^`]*`", "", line)):
            if is_external(link):
                external += 1
                continue
            parts = urllib.parse.urlsplit(link)
            target = os.path.normpath(os.path.join(base, urllib.parse.unquote(parts.path))) \
                if parts.path else os.path.abspath(path)
            checked += 1
            where = f"{path}:{number}"
            if not os.path.exists(target):
                broken.append(f"{where}: {link}: no file {os.path.relpath(target)}")
                continue
            fragment = urllib.parse.unquote(parts.fragment)
            if fragment and target.endswith(".md") and fragment not in markdown_anchors(target):
                broken.append(f"{where}: {link}: no heading #{fragment} in {os.path.relpath(target)}")
    return broken, checked, external


def run(book, markdown_files):
    broken, checked, external = check_book(book) if book else ([], 0, 0)
    print(f"{book}: {checked} internal links checked, {external} external not checked")
    md_checked = md_external = 0
    for path in markdown_files:
        b, c, e = check_markdown(path)
        broken += b
        md_checked, md_external = md_checked + c, md_external + e
    if markdown_files:
        print(f"{len(markdown_files)} Markdown files ({markdown_files[0]}, ...): "
              f"{md_checked} internal links checked, {md_external} external not checked")
    for line in broken:
        print(f"BROKEN {line}")
    return broken


def self_test():
    """A small book and README with one good and two broken links of each kind."""
    with tempfile.TemporaryDirectory() as tmp:
        book = os.path.join(tmp, "book")
        os.makedirs(os.path.join(book, "sub"))
        with open(os.path.join(book, "index.html"), "w") as fh:
            fh.write('<h1 id="top">t</h1><a href="sub/page.html#here">ok</a>'
                     '<a href="sub/gone.html">no file</a><a href="sub/page.html#nowhere">no id</a>'
                     '<a href="https://example.org/x">external</a><img src="sub/fig.png">')
        with open(os.path.join(book, "sub", "page.html"), "w") as fh:
            fh.write('<h2 id="here">h</h2><a href="../index.html#top">back</a>')
        with open(os.path.join(book, "sub", "fig.png"), "wb") as fh:
            fh.write(b"\x89PNG")
        readme = os.path.join(tmp, "README.md")
        with open(os.path.join(tmp, "doc.md"), "w") as fh:
            fh.write("# A title\n\n## Getting started: the two commands\n")
        with open(readme, "w") as fh:
            fh.write("[ok](doc.md#getting-started-the-two-commands) [gone](missing.md)\n"
                     "[bad anchor](doc.md#nowhere) `[code](not-a-link.md)`\n"
                     "```\n[fenced](not-a-link-either.md)\n```\n![fig](book/sub/fig.png)\n")
        with contextlib.redirect_stdout(io.StringIO()):
            broken = run(book, [readme])
        want = ["sub/gone.html", "#nowhere", "missing.md", "doc.md#nowhere"]
        missed = [w for w in want if not any(w in b for b in broken)]
        assert not missed, f"self-test: not caught: {missed}"
        assert len(broken) == 4, f"self-test: expected 4 broken links, got {broken}"
    print("check_book_links.py --self-test: broken files and anchors are caught (4 of 4)")


def main(argv):
    if argv == ["--self-test"]:
        self_test()
        return 0
    if not argv or argv[0].startswith("-"):
        print(__doc__, file=sys.stderr)
        return 2
    book, files = argv[0], argv[1:]
    if not os.path.isfile(os.path.join(book, "index.html")):
        print(f"{book}: no index.html (run `mdbook build docs` first)", file=sys.stderr)
        return 2
    return 1 if run(book, files) else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
