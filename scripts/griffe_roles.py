"""A griffe extension for the API docs (``mkdocs.yml``): the docstrings' Sphinx
roles (``:class:`~treesway.scene.Scene```, ``:func:`load_scene```, ...)
become cross-references, and reST's ``text::`` before an indented example
becomes ``text:`` (Markdown shows the indented block as code by itself).

A role's target is resolved where the docstring stands (its module's names and
imports, then the enclosing scopes), like Python would; a target that is
documented becomes a link, any other stays code (an *optional* reference, so
a page that does not document every private helper builds without warnings).
"""

from __future__ import annotations

import html
import re
from typing import Any

import griffe

ROLE = re.compile(r":(?:py:)?(?:class|func|meth|attr|mod|data|exc|obj|const):`(~?)([^`]+)`")
LITERAL_ALONE = re.compile(r"(?m)^[ \t]*::[ \t]*$")  # a line that is only "::"
LITERAL_END = re.compile(r"(?m)(\S)::[ \t]*$")  # "text::" at the end of a line
EXPLICIT = re.compile(r"^(.*?)\s*<([^<>\s]+)>$")  # :func:`title <target>`


def _module(obj: Any) -> Any:
    while obj is not None and not obj.is_module:
        obj = obj.parent
    return obj


def _resolve(obj: Any, target: str) -> str | None:
    """Full dotted path of ``target`` as seen from ``obj``, or None."""
    if target.startswith("."):
        mod = _module(obj)
        if mod is None:
            return None
        base = mod if mod.is_package else mod.parent
        up = len(target) - len(target.lstrip("."))
        for _ in range(up - 1):
            base = base.parent if base is not None else None
        return f"{base.path}.{target.lstrip('.')}" if base is not None else None
    first, _, rest = target.partition(".")
    try:
        full = obj.resolve(first)
    except Exception:  # griffe.NameResolutionError, or a scope griffe cannot walk
        if first == _module(obj).path.split(".")[0]:
            return target  # an absolute path of this package
        return None
    return f"{full}.{rest}" if rest else full


def _rewrite(obj: Any, text: str) -> str:
    def repl(m: re.Match) -> str:
        tilde, target = m.group(1), m.group(2).strip()
        explicit = EXPLICIT.match(target)
        if explicit:
            title, target = explicit.group(1), explicit.group(2)
        elif tilde:
            title = target.rsplit(".", 1)[-1]
        else:
            title = target
        full = _resolve(obj, target)
        code = f"<code>{html.escape(title)}</code>"
        if full is None:
            return code
        return f'<autoref identifier="{html.escape(full)}" optional>{code}</autoref>'

    text = LITERAL_END.sub(r"\1:", LITERAL_ALONE.sub("", text))
    return ROLE.sub(repl, text)


def _walk(obj: Any, seen: set[int]) -> None:
    if id(obj) in seen or obj.is_alias:
        return
    seen.add(id(obj))
    if obj.docstring is not None and ":" in obj.docstring.value:
        obj.docstring.value = _rewrite(obj, obj.docstring.value)
    for member in obj.members.values():
        if not member.is_alias:
            _walk(member, seen)


class SphinxRoles(griffe.Extension):
    """Rewrite Sphinx roles into optional cross-references once a package is loaded."""

    def on_package(self, *, pkg: Any, **kwargs: Any) -> None:  # griffe 2
        _walk(pkg, set())

    def on_package_loaded(self, *, pkg: Any, **kwargs: Any) -> None:  # griffe 1
        _walk(pkg, set())
