"""Griffe extension: the reST markup of chester_qp's docstrings, as Markdown.

chester_qp's docstrings are numpy style, which mkdocstrings parses, but their inline
markup is reST: ``:math:`...```, ``.. math::`` blocks and Sphinx cross-reference roles
(``:class:`~chester_qp.PointTask```, ``:func:``, ``:meth:``, ...). Markdown would show
those as literal text, so before mkdocstrings parses a docstring this extension rewrites

- ``:math:`x``` as ``\\(x\\)`` and a ``.. math::`` block as ``\\[ ... \\]``, which
  ``pymdownx.arithmatex`` (see ``mkdocs.yml``) hands to MathJax;
- a cross-reference role as an optional autoref: a link where the target is documented
  on some page, plain code where it is not (a private helper, ``mink.Task``), never a
  broken link or a build warning;
- a paragraph ending in ``::`` (a reST literal block follows) as one ending in ``:``.

It is loaded by path from ``mkdocs.yml`` (``extensions: [docs/griffe_rst.py]``) and
changes nothing in the package.
"""

from __future__ import annotations

import html
import re
from typing import Any

import griffe

_MATH_ROLE = re.compile(r":math:`([^`]+)`")
_XREF_ROLE = re.compile(
    r":(?:py:)?(?P<role>class|func|meth|attr|mod|data|exc|obj|const|type):"
    r"`(?P<tilde>~?)(?P<body>[^`]+)`"
)
_EXPLICIT_TITLE = re.compile(r"^(?P<title>.*?)\s*<(?P<target>[^<>]+)>$", re.DOTALL)
_MATH_DIRECTIVE = re.compile(r"^(?P<indent>[ \t]*)\.\. math::[ \t]*(?P<rest>.*)$")


def _indent(line: str) -> int:
    return len(line) - len(line.lstrip())


def _math_blocks(text: str) -> str:
    """``.. math::`` directives (one-line or indented block) as ``\\[ ... \\]`` blocks."""
    lines = text.split("\n")
    out: list[str] = []
    i = 0
    while i < len(lines):
        match = _MATH_DIRECTIVE.match(lines[i])
        if match is None:
            out.append(lines[i])
            i += 1
            continue
        indent = match["indent"]
        body = [match["rest"].strip()] if match["rest"].strip() else []
        i += 1
        # The directive's content: every following line indented deeper than the
        # directive, blank lines included, up to the first line that is not.
        while i < len(lines) and (not lines[i].strip() or _indent(lines[i]) > len(indent)):
            body.append(lines[i].strip())
            i += 1
        while body and not body[-1]:
            body.pop()
        # Blank lines inside a reST math block separate equations; a blank line would
        # end arithmatex's block, so several equations stand one under the other.
        equations = [eq.strip() for eq in "\n".join(body).split("\n\n") if eq.strip()]
        if len(equations) > 1:
            body = [r"\begin{gathered}", " \\\\\n".join(equations), r"\end{gathered}"]
        if out and out[-1].strip():
            out.append("")
        out.append(f"{indent}\\[")
        out.extend(f"{indent}{line}" for line in "\n".join(body).split("\n"))
        out.append(f"{indent}\\]")
        if i < len(lines) and lines[i].strip():
            out.append("")
    return "\n".join(out)


def _literal_markers(text: str) -> str:
    """``text::`` (reST: a literal block follows) as ``text:``; a lone ``::`` goes."""
    text = re.sub(r"(?m)^([ \t]*)::[ \t]*$", "", text)
    return re.sub(r"(?m)(\S)::[ \t]*$", r"\1:", text)


def _target_path(obj: griffe.Object, role: str, target: str) -> str | None:
    """The full path of a cross-reference's target seen from ``obj``, if it has one."""
    target = target.strip().rstrip("()")
    if target.startswith("."):
        # Relative to the module (or package) the object is defined in.
        module = obj if isinstance(obj, griffe.Module) else obj.module
        base = module if module.is_package else module.parent or module
        return f"{base.path}.{target.lstrip('.')}"
    head, _, tail = target.partition(".")
    scopes: list[griffe.Object] = [obj]
    if role in {"meth", "attr"} and obj.parent is not None:
        scopes.append(obj.parent)
    for scope in scopes:
        try:
            resolved = scope.resolve(head)
        except (griffe.NameResolutionError, AttributeError):
            continue
        return f"{resolved}.{tail}" if tail else resolved
    return target if "." in target else None


def _xref(obj: griffe.Object, match: re.Match[str]) -> str:
    body = match["body"]
    explicit = _EXPLICIT_TITLE.match(body)
    if explicit:
        title, target = explicit["title"], explicit["target"]
    else:
        target = body
        title = body.strip().lstrip(".")
        if match["tilde"]:
            title = title.rsplit(".", 1)[-1]
    code = f"<code>{html.escape(title)}</code>"
    path = _target_path(obj, match["role"], target)
    if path is None:
        return code
    return f'<autoref identifier="{html.escape(path)}" optional>{code}</autoref>'


def rst_to_markdown(obj: griffe.Object, text: str) -> str:
    """The docstring ``text`` of ``obj`` with its reST markup as Markdown."""
    text = _math_blocks(text)
    text = _MATH_ROLE.sub(lambda m: "\\(" + " ".join(m[1].split()) + "\\)", text)
    text = _XREF_ROLE.sub(lambda m: _xref(obj, m), text)
    return _literal_markers(text)


class RstMarkup(griffe.Extension):
    """Rewrite every docstring's reST markup once the package is loaded."""

    def on_package(self, *, pkg: griffe.Module, **kwargs: Any) -> None:
        self._convert(pkg, set())

    def _convert(self, obj: griffe.Object, seen: set[str]) -> None:
        if obj.path in seen:
            return
        seen.add(obj.path)
        if obj.docstring is not None:
            obj.docstring.value = rst_to_markdown(obj, obj.docstring.value)
        for member in obj.members.values():
            if not member.is_alias:
                self._convert(member, seen)
