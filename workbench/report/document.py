"""The report's document model and its two renderers, Markdown and HTML.

A :class:`Document` is a list of typed blocks: :class:`Heading` (a section), :class:`Paragraph`,
:class:`Bullets`, :class:`Table` (a header and rows of cells; the claims are one), :class:`Image`
(a figure) and :class:`Code`. Text is a string, a :class:`Link`, or a sequence of both.
:func:`render_markdown` and :func:`render_html` render the same blocks, so the two pages say the
same thing; no Markdown library is needed.

:func:`pipe_table` renders a table of inline cells with the workbench's one Markdown table
renderer, :func:`workbench.markdown.pipe_table` (the report's table files use it through
:func:`markdown_table`); :func:`format_value` is the one way a number is printed in a cell.
"""

from __future__ import annotations

import html
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from workbench import markdown


@dataclass(frozen=True)
class Link:
    text: str
    href: str


#: Inline text: a string, a link, or a sequence of both.
Inline = str | Link | Sequence[str | Link]


@dataclass(frozen=True)
class Heading:
    """A section title, ``level`` 1-3."""

    text: Inline
    level: int = 2


@dataclass(frozen=True)
class Paragraph:
    text: Inline


@dataclass(frozen=True)
class Bullets:
    items: tuple[Inline, ...]


@dataclass(frozen=True)
class Table:
    """A table of already formatted cells; a column called ``verdict`` is coloured in HTML."""

    header: tuple[str, ...]
    rows: tuple[tuple[Inline, ...], ...]


@dataclass(frozen=True)
class Image:
    """A figure: its alternative text and the path relative to the page."""

    alt: str
    src: str


@dataclass(frozen=True)
class Code:
    text: str


Block = Heading | Paragraph | Bullets | Table | Image | Code


@dataclass
class Document:
    """The page: a title and its blocks in order."""

    title: str
    blocks: list[Block] = field(default_factory=list)

    def add(self, block: Block) -> None:
        self.blocks.append(block)


# ------------------------------------------------------------------ cells
def format_value(x: object, decimals: int | None = None) -> str:
    """One cell's text: booleans as yes/no, NaN as "—", ±inf as "∞"/"−∞", floats with
    ``decimals`` decimals (6 significant digits when None), anything else as ``str``."""
    if x is None:
        return ""
    if isinstance(x, bool | np.bool_):
        return "yes" if x else "no"
    if isinstance(x, int | np.integer):
        return str(int(x))
    if isinstance(x, float | np.floating):
        v = float(x)
        if math.isnan(v):
            return "—"
        if math.isinf(v):
            return "∞" if v > 0 else "−∞"
        if decimals is None:
            return f"{v:.6g}"
        return f"{v:.{decimals}f}"
    return str(x)


def _parts(text: Inline) -> list[str | Link]:
    return [text] if isinstance(text, str | Link) else list(text)


def _inline_md(text: Inline) -> str:
    return "".join(f"[{p.text}]({p.href})" if isinstance(p, Link) else str(p) for p in _parts(text))


def _inline_html(text: Inline) -> str:
    out = []
    for p in _parts(text):
        if isinstance(p, Link):
            out.append(f'<a href="{html.escape(p.href, quote=True)}">{html.escape(p.text)}</a>')
        else:
            out.append(html.escape(str(p)))
    return "".join(out)


def pipe_table(header: Sequence[Inline], rows: Sequence[Sequence[Inline]]) -> str:
    """A Markdown pipe table of inline cells (links as Markdown links), by
    :func:`workbench.markdown.pipe_table`."""
    return markdown.pipe_table(
        [_inline_md(h) for h in header], [[_inline_md(c) for c in r] for r in rows]
    )


def markdown_table(df: pd.DataFrame, *, decimals: Mapping[str, int] | int | None = None) -> str:
    """``df`` (no index) as a :func:`pipe_table`, each value by :func:`format_value`.

    ``decimals`` is one count for every float column, or a mapping column -> count; columns
    not named are printed with 6 significant digits.
    """
    if not isinstance(df, pd.DataFrame):
        raise ValueError("df: must be a pandas DataFrame")
    cols = [str(c) for c in df.columns]

    def digits(c: str) -> int | None:
        return decimals.get(c) if isinstance(decimals, Mapping) else decimals

    rows = [
        [format_value(v, digits(c)) for c, v in zip(cols, row, strict=True)]
        for row in df.itertuples(index=False)
    ]
    return pipe_table(cols, rows)


# ------------------------------------------------------------------ Markdown
def _block_md(b: Block) -> list[str]:
    if isinstance(b, Heading):
        return ["#" * b.level + " " + _inline_md(b.text), ""]
    if isinstance(b, Paragraph):
        return [_inline_md(b.text), ""]
    if isinstance(b, Bullets):
        return [f"- {_inline_md(item)}" for item in b.items] + [""]
    if isinstance(b, Table):
        return [pipe_table(b.header, b.rows), ""]
    if isinstance(b, Image):
        return [f"![{b.alt}]({b.src})", ""]
    if isinstance(b, Code):
        return ["```", b.text, "```", ""]
    raise ValueError(f"block: unknown block type {type(b).__name__}")


def render_markdown(doc: Document) -> str:
    """The document as GitHub-flavoured Markdown."""
    out: list[str] = []
    for b in doc.blocks:
        out += _block_md(b)
    return "\n".join(out).rstrip() + "\n"


# ------------------------------------------------------------------ HTML
_CSS = """
body { font-family: system-ui, sans-serif; max-width: 1100px; margin: 2em auto; padding: 0 1em;
       line-height: 1.45; color: #222; }
table { border-collapse: collapse; margin: 0.6em 0 1.2em; font-size: 0.9em; }
th, td { border: 1px solid #ccc; padding: 0.25em 0.6em; text-align: left; vertical-align: top; }
th { background: #f3f3f3; }
img { max-width: 100%; border: 1px solid #ddd; margin: 0.3em 0 1em; }
code, pre { background: #f6f6f6; padding: 0.1em 0.3em; }
.verdict-reproduces { color: #1a7f37; font-weight: 600; }
.verdict-does-not-reproduce { color: #b42318; font-weight: 600; }
"""


def _table_html(b: Table) -> list[str]:
    out = ["<table><thead><tr>"]
    out.append("".join(f"<th>{_inline_html(h)}</th>" for h in b.header))
    out.append("</tr></thead><tbody>")
    for r in b.rows:
        cells = []
        for h, c in zip(b.header, r, strict=True):
            cls = ' class="verdict-' + str(c).replace(" ", "-") + '"' if h == "verdict" else ""
            cells.append(f"<td{cls}>{_inline_html(c)}</td>")
        out.append("<tr>" + "".join(cells) + "</tr>")
    out.append("</tbody></table>")
    return out


def _block_html(b: Block) -> list[str]:
    if isinstance(b, Heading):
        return [f"<h{b.level}>{_inline_html(b.text)}</h{b.level}>"]
    if isinstance(b, Paragraph):
        return [f"<p>{_inline_html(b.text)}</p>"]
    if isinstance(b, Bullets):
        return ["<ul>" + "".join(f"<li>{_inline_html(i)}</li>" for i in b.items) + "</ul>"]
    if isinstance(b, Table):
        return _table_html(b)
    if isinstance(b, Image):
        src = html.escape(b.src, quote=True)
        return [f'<img src="{src}" alt="{html.escape(b.alt)}" loading="lazy">']
    if isinstance(b, Code):
        return [f"<pre><code>{html.escape(b.text)}</code></pre>"]
    raise ValueError(f"block: unknown block type {type(b).__name__}")


def render_html(doc: Document) -> str:
    """The document as a standalone HTML page."""
    out = [
        "<!DOCTYPE html>",
        '<html lang="en"><head><meta charset="utf-8">',
        f"<title>{html.escape(doc.title)}</title>",
        f"<style>{_CSS}</style></head><body>",
    ]
    for b in doc.blocks:
        out += _block_html(b)
    out.append("</body></html>")
    return "\n".join(out) + "\n"


__all__ = [
    "Block",
    "Bullets",
    "Code",
    "Document",
    "Heading",
    "Image",
    "Inline",
    "Link",
    "Paragraph",
    "Table",
    "format_value",
    "markdown_table",
    "pipe_table",
    "render_html",
    "render_markdown",
]
