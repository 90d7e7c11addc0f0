#!/usr/bin/env bash
# The book (docs/, mdBook): installs mdbook when it is missing, builds the book into docs/book/
# (ignored by git) and checks every internal link and anchor of the built book, of README.md
# and of the chapters' Markdown (scripts/check_book_links.py, which first checks that it
# catches broken links).
# Run by scripts/test.sh; `bash scripts/test_book.sh` alone takes seconds once mdbook is there.
set -euo pipefail
cd "$(dirname "$0")/.."

MDBOOK_VERSION=0.5.4
mdbook=target/mdbook/bin/mdbook
if ! "$mdbook" --version 2>/dev/null | grep -qx "mdbook v$MDBOOK_VERSION"; then
  if command -v mdbook >/dev/null && mdbook --version | grep -qx "mdbook v$MDBOOK_VERSION"; then
    mdbook=$(command -v mdbook)
  else
    # Unoptimised and without debug info (like the gungraun-runner of instruction_gate.sh):
    # building mdbook is the cost here, not running it on a few pages. Only the `search`
    # feature: `serve` and `watch` (a web server and a file watcher) are not needed to build.
    echo "installing mdbook $MDBOOK_VERSION into target/mdbook"
    start=$SECONDS
    CARGO_PROFILE_RELEASE_OPT_LEVEL=0 CARGO_PROFILE_RELEASE_DEBUG=false \
      cargo install mdbook --locked --version "$MDBOOK_VERSION" \
      --no-default-features --features search --root target/mdbook
    echo "mdbook $MDBOOK_VERSION installed in $((SECONDS - start)) s"
  fi
fi

rm -rf docs/book
start=$SECONDS
"$mdbook" build docs
echo "book built in $((SECONDS - start)) s: docs/book/index.html"

python3 scripts/check_book_links.py --self-test
# The built book (mdBook's anchors), and README.md and the chapters as GitHub renders them.
mapfile -t chapters < <(find docs/src -name '*.md' | sort)
python3 scripts/check_book_links.py docs/book README.md "${chapters[@]}"
