"""TeX in a chapter's Markdown, rendered to MathML when the HTML book is built.

The chapters write their equations as Jupyter does, ``$...$`` inline and ``$$...$$`` displayed,
so that JupyterLab renders them (with its bundled MathJax). The HTML book is read offline and
loads no script, so it cannot run MathJax; instead every equation is converted at build time to
MathML (``latex2mathml``), which Chromium and Firefox render natively. What is not an equation
is left alone: code spans and fenced code blocks (where ``$`` is a shell prompt or a format
string), an escaped ``\\$``, and dollars that do not pair as pandoc pairs them (an opening ``$``
is followed by a non-space, a closing one follows a non-space and is not followed by a digit: so
"from $5 to $6" is two amounts, "$4\\pi$" an equation).

No chapter explains it; the book's pages on decisions and measurements describe it.
"""

from __future__ import annotations

import html
import re

__all__ = ["TexError", "markdown_tex_to_mathml", "has_tex"]


class TexError(ValueError):
    """An equation latex2mathml cannot read; the message quotes it."""


_FENCE = re.compile(r"^(```|~~~).*?^\1[^\n]*$", re.S | re.M)
_CODE_SPAN = re.compile(r"(`+)(?!`).*?(?<!`)\1(?!`)", re.S)
_DISPLAY = re.compile(r"\$\$(.+?)\$\$", re.S)
_INLINE = re.compile(r"(?<![\\$])\$(?![\s$])([^$]+?)(?<![\s\\])\$(?!\d)", re.S)


def _protect(text: str) -> tuple[str, list[str]]:
    """Code blocks, code spans and escaped dollars out of the way, as placeholders."""
    kept: list[str] = []

    def keep(m: re.Match) -> str:
        kept.append(m.group(0))
        return f"\x00{len(kept) - 1}\x00"

    text = _FENCE.sub(keep, text)
    text = _CODE_SPAN.sub(keep, text)
    text = text.replace("\\$", "\x01")
    return text, kept


def _restore(text: str, kept: list[str]) -> str:
    text = text.replace("\x01", "\\$")
    return re.sub(r"\x00(\d+)\x00", lambda m: kept[int(m.group(1))], text)


def _convert(tex: str, display: str, where: str) -> str:
    from latex2mathml.converter import convert

    try:
        mathml = convert(tex.strip(), display=display)
    except Exception as exc:  # latex2mathml raises its own exception types, and sometimes bare ones
        raise TexError(f"{where}: cannot render the equation {tex.strip()!r} ({type(exc).__name__}: {exc})") from None
    unknown = re.findall(r">(\\[A-Za-z]+)<", mathml)  # latex2mathml keeps a command it does not know as text
    if unknown:
        raise TexError(f"{where}: cannot render the equation {tex.strip()!r} (unknown TeX command {', '.join(unknown)})")
    # the TeX source travels with the rendering, as MathML's own annotation (copy-paste, screen readers)
    annotation = f'<annotation encoding="application/x-tex">{html.escape(" ".join(tex.split()))}</annotation>'
    m = re.fullmatch(r"(<math[^>]*>)(.*)(</math>)", mathml, flags=re.S)
    mathml = f"{m.group(1)}<semantics>{m.group(2)}{annotation}</semantics>{m.group(3)}" if m else mathml
    return _MARKDOWN_TEXT.sub(lambda t: t.group(0).translate(_AS_ENTITIES), mathml)


# The MathML goes back into Markdown, whose parser would read `_` `*` `\` ... in its text (the TeX of
# the annotation, an \text{}) as emphasis and escapes: as numeric entities they reach the page as typed.
_MARKDOWN_TEXT = re.compile(r"(?<=>)[^<]+(?=<)")
_AS_ENTITIES = {ord(c): f"&#{ord(c)};" for c in "\\_*`[]~$|"}


def markdown_tex_to_mathml(text: str, where: str = "markdown") -> str:
    """``text`` with every ``$$...$$`` and ``$...$`` equation replaced by its MathML."""
    text, kept = _protect(text)
    text = _DISPLAY.sub(lambda m: _convert(m.group(1), "block", where), text)
    text = _INLINE.sub(lambda m: _convert(m.group(1), "inline", where), text)
    return _restore(text, kept)


def has_tex(text: str) -> bool:
    """Whether Markdown still holds an equation in TeX delimiters (code and escaped dollars aside)."""
    text, _ = _protect(text)
    return bool(_DISPLAY.search(text) or _INLINE.search(text) or re.search(r"\\\(|\\\[", text))
