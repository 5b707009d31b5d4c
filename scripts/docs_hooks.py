"""MkDocs hooks (``mkdocs.yml``): the docs pages link to files of the
repository outside ``docs/`` (``../examples/y-tree.json``), which work when the
pages are read in the repository; the site gets a copy of each such file and
the link points to it."""

from __future__ import annotations

import posixpath
import re
from pathlib import Path
from typing import Any

from mkdocs.structure.files import File

LINK = re.compile(r"\]\((\.\./[^)\s#]+)\)")
PREFIX = "repo"


def _targets(docs: Path) -> dict[str, Path]:
    """Page-relative links that leave docs/ -> the repository file they name."""
    root = docs.parent.resolve()
    out: dict[str, Path] = {}
    for page in docs.rglob("*.md"):
        for link in LINK.findall(page.read_text(encoding="utf-8")):
            target = (page.parent / link).resolve()
            if target.is_file() and root in target.parents and docs.resolve() not in target.parents:
                out[target.relative_to(root).as_posix()] = target
    return out


def on_files(files: Any, config: Any) -> Any:
    docs = Path(config["docs_dir"])
    for rel, path in _targets(docs).items():
        files.append(File.generated(config, f"{PREFIX}/{rel}", abs_src_path=str(path)))
    return files


def on_page_markdown(markdown: str, page: Any, config: Any, files: Any) -> str:
    docs = Path(config["docs_dir"]).resolve()
    root = docs.parent
    page_dir = (docs / page.file.src_uri).parent

    def repl(m: re.Match) -> str:
        target = (page_dir / m.group(1)).resolve()
        if not target.is_file() or docs in target.parents or root not in target.parents:
            return m.group(0)
        copy = posixpath.join(PREFIX, target.relative_to(root).as_posix())
        here = page_dir.relative_to(docs).as_posix()
        return f"]({posixpath.relpath(copy, here)})"

    return LINK.sub(repl, markdown)
