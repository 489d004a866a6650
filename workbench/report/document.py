"""The report's document model and its two renderers, Markdown and HTML.

A :class:`Document` is a list of typed blocks: :class:`Heading`, :class:`Paragraph`,
:class:`Bullets`, :class:`Table` (a header and rows of cells, a cell optionally a :class:`Cell`
with a class that colours it in HTML; the claims are one), :class:`Image`, :class:`Figure` (an
anchored image with its title and caption), :class:`Code`, :class:`Section` (an anchored
section holding blocks; collapsible in HTML) and :class:`Contents` (the table of contents,
filled from the document's sections). Text is a string, a :class:`Link`, or a sequence of both.
:func:`render_markdown` and :func:`render_html` render the same blocks, so the two pages say the
same thing; no Markdown library is needed. Anchors are ids in HTML and ``<a id>`` tags in
Markdown; :func:`check_anchors` refuses a document with a duplicate or malformed one.

:func:`pipe_table` renders a table of inline cells with the workbench's one Markdown table
renderer, :func:`workbench.markdown.pipe_table` (the report's table files use it through
:func:`markdown_table`); :func:`format_value` is the one way a number is printed in a cell.
"""

from __future__ import annotations

import html
import math
import re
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
    """A title, ``level`` 1-3, with an optional ``anchor`` (id)."""

    text: Inline
    level: int = 2
    anchor: str = ""


@dataclass(frozen=True)
class Paragraph:
    text: Inline


@dataclass(frozen=True)
class Bullets:
    items: tuple[Inline, ...]


@dataclass(frozen=True)
class Cell:
    """A table cell with a class (``css``) that colours it in HTML; Markdown shows the text."""

    text: Inline
    css: str = ""


@dataclass(frozen=True)
class Table:
    """A table of already formatted cells (inline text or :class:`Cell`); a column called
    ``verdict`` is coloured in HTML. ``anchor`` is its id."""

    header: tuple[str, ...]
    rows: tuple[tuple[Inline | Cell, ...], ...]
    anchor: str = ""


@dataclass(frozen=True)
class Image:
    """A figure: its alternative text and the path relative to the page."""

    alt: str
    src: str


@dataclass(frozen=True)
class Figure:
    """An anchored figure: ``title`` (with links to its files), ``caption`` and the image."""

    anchor: str
    title: Inline
    caption: str
    src: str
    alt: str


@dataclass(frozen=True)
class Code:
    text: str


@dataclass(frozen=True)
class Contents:
    """The table of contents: every :class:`Section` of the document down to ``depth``
    levels, each a link to its anchor (nested sections on the same line as their parent)."""

    title: str = "Contents"
    depth: int = 2


@dataclass
class Section:
    """An anchored section: a heading of ``level`` and its blocks.

    ``collapsible`` sections are ``<details>`` in HTML (closed unless ``open``); following a
    link to an anchor inside one opens it. Markdown renders a heading and the blocks. ``toc``
    is a shorter title for the table of contents.
    """

    title: str
    anchor: str
    level: int = 2
    blocks: list[Block] = field(default_factory=list)
    collapsible: bool = False
    open: bool = False
    toc: str = ""

    @property
    def toc_title(self) -> str:
        """The section's entry in the :class:`Contents` (``toc``, default the title)."""
        return self.toc or self.title

    def add(self, block: Block) -> Block:
        self.blocks.append(block)
        return block


@dataclass(frozen=True)
class Columns:
    """Columns of blocks side by side in HTML (the provenance beside the contents), one after
    the other in Markdown."""

    columns: tuple[tuple, ...]


Block = Heading | Paragraph | Bullets | Table | Image | Figure | Code | Contents | Section | Columns


@dataclass
class Document:
    """The page: a title and its blocks in order."""

    title: str
    blocks: list[Block] = field(default_factory=list)

    def add(self, block: Block) -> Block:
        self.blocks.append(block)
        return block


#: What an anchor may be: lower-case letters, digits and ``-``, starting with a letter.
ANCHOR_RE = re.compile(r"^[a-z][a-z0-9-]*$")


def _anchors(blocks: Sequence[Block]) -> list[str]:
    out: list[str] = []
    for b in blocks:
        a = getattr(b, "anchor", "")
        if a:
            out.append(a)
        if isinstance(b, Section):
            out += _anchors(b.blocks)
        if isinstance(b, Columns):
            out += [a for col in b.columns for a in _anchors(col)]
    return out


def check_anchors(doc: Document) -> list[str]:
    """Every anchor of ``doc`` in order; ``ValueError`` naming a duplicate or malformed one."""
    seen: set[str] = set()
    anchors = _anchors(doc.blocks)
    for a in anchors:
        if not ANCHOR_RE.match(a):
            raise ValueError(f"anchor: {a!r} must match {ANCHOR_RE.pattern}")
        if a in seen:
            raise ValueError(f"anchor: {a!r} is used twice")
        seen.add(a)
    return anchors


def _toc(blocks: Sequence[Block], depth: int) -> list[tuple[Section, list]]:
    """Sections of ``blocks`` as (section, children) down to ``depth`` levels."""
    out = []
    for b in blocks:
        if isinstance(b, Section):
            out.append((b, _toc(b.blocks, depth - 1) if depth > 1 else []))
    return out


# ------------------------------------------------------------------ cells
def _unsigned_zero(text: str) -> str:
    """``"-0.0000"`` -> ``"0.0000"``: a number that prints as zero carries no sign."""
    if text.startswith("-") and float(text) == 0.0:
        return text[1:]
    return text


def format_value(x: object, decimals: int | None = None, *, significant: int = 6) -> str:
    """One cell's text, the report's one rule for numbers: booleans as yes/no, NaN as "—",
    ±inf as "∞"/"−∞", floats with ``decimals`` decimals (``significant`` digits when None)
    and no sign on a value that prints as zero (never ``-0.0000``), anything else as
    ``str``."""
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
        text = f"{v:.{significant}g}" if decimals is None else f"{v:.{decimals}f}"
        return _unsigned_zero(text)
    return str(x)


def _parts(text: Inline) -> list[str | Link]:
    return [text] if isinstance(text, str | Link) else list(text)


def _inline_md(text: Inline | Cell) -> str:
    if isinstance(text, Cell):
        return _inline_md(text.text)
    return "".join(f"[{p.text}]({p.href})" if isinstance(p, Link) else str(p) for p in _parts(text))


def _inline_html(text: Inline) -> str:
    out = []
    for p in _parts(text):
        if isinstance(p, Link):
            out.append(f'<a href="{html.escape(p.href, quote=True)}">{html.escape(p.text)}</a>')
        else:
            out.append(html.escape(str(p)))
    return "".join(out)


def pipe_table(header: Sequence[Inline], rows: Sequence[Sequence[Inline | Cell]]) -> str:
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
def _md_anchor(anchor: str) -> str:
    return f' <a id="{anchor}"></a>' if anchor else ""


def _toc_md(doc: Document, c: Contents) -> list[str]:
    out = [f"**{c.title}**", ""]
    for sec, children in _toc(doc.blocks, c.depth):
        line = f"- [{sec.toc_title}](#{sec.anchor})"
        if children:
            line += ": " + " · ".join(f"[{s.toc_title}](#{s.anchor})" for s, _ in children)
        out.append(line)
    return [*out, ""]


def _block_md(b: Block, doc: Document) -> list[str]:
    if isinstance(b, Section):
        out = ["#" * b.level + " " + b.title + _md_anchor(b.anchor), ""]
        for child in b.blocks:
            out += _block_md(child, doc)
        return out
    if isinstance(b, Contents):
        return _toc_md(doc, b)
    if isinstance(b, Columns):
        return [line for col in b.columns for c in col for line in _block_md(c, doc)]
    if isinstance(b, Figure):
        return [
            _md_anchor(b.anchor).strip(),
            "",
            "**" + _inline_md(b.title) + "**",
            "",
            b.caption,
            "",
            f"![{b.alt}]({b.src})",
            "",
        ]
    if isinstance(b, Heading):
        return ["#" * b.level + " " + _inline_md(b.text) + _md_anchor(b.anchor), ""]
    if isinstance(b, Paragraph):
        return [_inline_md(b.text), ""]
    if isinstance(b, Bullets):
        return [f"- {_inline_md(item)}" for item in b.items] + [""]
    if isinstance(b, Table):
        head = [_md_anchor(b.anchor).strip(), ""] if b.anchor else []
        return [*head, pipe_table(b.header, b.rows), ""]
    if isinstance(b, Image):
        return [f"![{b.alt}]({b.src})", ""]
    if isinstance(b, Code):
        return ["```", b.text, "```", ""]
    raise ValueError(f"block: unknown block type {type(b).__name__}")


def render_markdown(doc: Document) -> str:
    """The document as GitHub-flavoured Markdown."""
    check_anchors(doc)
    out: list[str] = []
    for b in doc.blocks:
        out += _block_md(b, doc)
    return "\n".join(out).rstrip() + "\n"


# ------------------------------------------------------------------ HTML
_CSS = """
body { font-family: system-ui, sans-serif; max-width: 1100px; margin: 1.2em auto; padding: 0 1em;
       line-height: 1.45; color: #222; }
h1 { margin: 0.2em 0 0.3em; font-size: 1.7em; }
table { border-collapse: collapse; margin: 0.6em 0 1.2em; font-size: 0.9em; }
th, td { border: 1px solid #ccc; padding: 0.25em 0.6em; text-align: left; vertical-align: top; }
th { background: #f3f3f3; }
img { max-width: 100%; border: 1px solid #ddd; margin: 0.3em 0 1em; }
code, pre { background: #f6f6f6; padding: 0.1em 0.3em; }
details { border-top: 1px solid #ddd; }
details > summary { cursor: pointer; padding: 0.2em 0; }
details > summary > h2, details > summary > h3 { display: inline; }
section > h3 { margin-top: 1.2em; }
figure { margin: 1em 0; }
figcaption { font-size: 0.92em; }
figcaption .caption { color: #444; }
nav.toc { font-size: 0.92em; }
nav.toc button { font-size: 0.85em; }
nav.toc ul { margin: 0.2em 0; padding-left: 1.2em; }
nav.toc li { margin: 0.1em 0; }
.front { display: grid; grid-template-columns: minmax(0, 1fr) minmax(0, 1fr); gap: 0 1.5em; }
.front table { font-size: 0.82em; margin: 0.3em 0; }
.front td { padding: 0.1em 0.4em; }
.front td:first-child { white-space: nowrap; }
.front td:last-child { word-break: break-all; }
.verdict-reproduces { color: #1a7f37; font-weight: 600; }
.verdict-does-not-reproduce { color: #b42318; font-weight: 600; }
td.grid-within { background: #e6f4ea; }
td.grid-better { background: #d2ecf9; }
td.grid-worse { background: #fde7e4; }
td.grid-not-measured, td.grid-no-thesis { background: #f3f3f3; color: #666; }
td.grid-same { background: #e6f4ea; }
td.grid-differs { background: #fff4d6; }
"""

#: Following a link to an anchor inside a closed ``<details>`` opens it (and its parents).
_SCRIPT = """
function wbOpenTo(id) {
  var el = document.getElementById(id);
  for (var e = el; e; e = e.parentElement) { if (e.tagName === 'DETAILS') e.open = true; }
  return el;
}
function wbFollowHash() {
  var id = decodeURIComponent(location.hash.slice(1));
  var el = id && wbOpenTo(id);
  if (el) el.scrollIntoView();
}
document.addEventListener('click', function (ev) {
  var a = ev.target.closest && ev.target.closest('a[href^="#"]');
  if (a) wbOpenTo(decodeURIComponent(a.getAttribute('href').slice(1)));
});
window.addEventListener('hashchange', wbFollowHash);
document.addEventListener('DOMContentLoaded', wbFollowHash);
function wbAll(open) {
  document.querySelectorAll('details').forEach(function (d) { d.open = open; });
}
"""


def _id(anchor: str) -> str:
    return f' id="{html.escape(anchor, quote=True)}"' if anchor else ""


def _table_html(b: Table) -> list[str]:
    out = [f"<table{_id(b.anchor)}><thead><tr>"]
    out.append("".join(f"<th>{_inline_html(h)}</th>" for h in b.header))
    out.append("</tr></thead><tbody>")
    for r in b.rows:
        cells = []
        for h, c in zip(b.header, r, strict=True):
            if isinstance(c, Cell):
                cls = f' class="{html.escape(c.css, quote=True)}"' if c.css else ""
                cells.append(f"<td{cls}>{_inline_html(c.text)}</td>")
                continue
            cls = ' class="verdict-' + str(c).replace(" ", "-") + '"' if h == "verdict" else ""
            cells.append(f"<td{cls}>{_inline_html(c)}</td>")
        out.append("<tr>" + "".join(cells) + "</tr>")
    out.append("</tbody></table>")
    return out


def _toc_html(doc: Document, c: Contents) -> list[str]:
    items = []
    for sec, children in _toc(doc.blocks, c.depth):
        li = f'<a href="#{html.escape(sec.anchor, quote=True)}">{html.escape(sec.toc_title)}</a>'
        if children:
            li += ": " + " · ".join(
                f'<a href="#{html.escape(s.anchor, quote=True)}">{html.escape(s.toc_title)}</a>'
                for s, _ in children
            )
        items.append(f"<li>{li}</li>")
    return [
        f'<nav class="toc"><strong>{html.escape(c.title)}</strong> '
        '<button type="button" onclick="wbAll(true)">expand all</button> '
        '<button type="button" onclick="wbAll(false)">collapse all</button>',
        "<ul>" + "".join(items) + "</ul></nav>",
    ]


def _section_html(b: Section, doc: Document) -> list[str]:
    h = f"<h{b.level}>{html.escape(b.title)}</h{b.level}>"
    body = [line for child in b.blocks for line in _block_html(child, doc)]
    if b.collapsible:
        op = " open" if b.open else ""
        return [f"<details{_id(b.anchor)}{op}><summary>{h}</summary>", *body, "</details>"]
    return [f"<section{_id(b.anchor)}>{h}", *body, "</section>"]


def _block_html(b: Block, doc: Document) -> list[str]:
    if isinstance(b, Section):
        return _section_html(b, doc)
    if isinstance(b, Columns):
        cols = [
            "<div>" + "\n".join(x for c in col for x in _block_html(c, doc)) + "</div>"
            for col in b.columns
        ]
        return ['<div class="front">', *cols, "</div>"]
    if isinstance(b, Contents):
        return _toc_html(doc, b)
    if isinstance(b, Figure):
        src = html.escape(b.src, quote=True)
        return [
            f"<figure{_id(b.anchor)}><figcaption><strong>{_inline_html(b.title)}</strong>"
            f'<br><span class="caption">{html.escape(b.caption)}</span></figcaption>',
            f'<img src="{src}" alt="{html.escape(b.alt)}" loading="lazy"></figure>',
        ]
    if isinstance(b, Heading):
        return [f"<h{b.level}{_id(b.anchor)}>{_inline_html(b.text)}</h{b.level}>"]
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
    check_anchors(doc)
    out = [
        "<!DOCTYPE html>",
        '<html lang="en"><head><meta charset="utf-8">',
        '<meta name="viewport" content="width=device-width, initial-scale=1">',
        f"<title>{html.escape(doc.title)}</title>",
        f"<style>{_CSS}</style>",
        f"<script>{_SCRIPT}</script></head><body>",
    ]
    for b in doc.blocks:
        out += _block_html(b, doc)
    out.append("</body></html>")
    return "\n".join(out) + "\n"


__all__ = [
    "ANCHOR_RE",
    "Block",
    "Bullets",
    "Cell",
    "Code",
    "Columns",
    "Contents",
    "Document",
    "Figure",
    "Heading",
    "Image",
    "Inline",
    "Link",
    "Paragraph",
    "Section",
    "Table",
    "check_anchors",
    "format_value",
    "markdown_table",
    "pipe_table",
    "render_html",
    "render_markdown",
]
