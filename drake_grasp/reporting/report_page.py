"""The report's index page: a list of blocks, rendered as Markdown (index.md) and HTML.

The page is built once as blocks (headings, lists, tables, images, links) so that both files
hold the same content; links are relative to the report folder, so the folder can be moved or
published as it is.
"""

from __future__ import annotations

import html
import os
from dataclasses import dataclass
from pathlib import Path

from drake_grasp.reporting.table_format import Table, arrow


@dataclass(frozen=True)
class Heading:
    """A section heading (level 1: the page title)."""

    text: str
    level: int = 2


@dataclass(frozen=True)
class Bullets:
    """A bulleted list of sentences."""

    lines: tuple[str, ...]


@dataclass(frozen=True)
class TableBlock:
    """A result table, inline, with links to its written files (.md, .tex)."""

    table: Table
    files: tuple[Path, ...]


@dataclass(frozen=True)
class Images:
    """Pictures shown one after the other: (alt text, file)."""

    images: tuple[tuple[str, Path], ...]


@dataclass(frozen=True)
class Links:
    """A list of links: (link text, file, text after the link)."""

    links: tuple[tuple[str, Path, str], ...]


Block = Heading | Bullets | TableBlock | Images | Links


def _relative(path: Path, out: Path) -> str:
    return Path(os.path.relpath(path, out)).as_posix()


def page_markdown(blocks: list[Block], out: Path) -> str:
    """The page as GitHub Markdown, links relative to ``out``."""
    lines: list[str] = []
    for block in blocks:
        if isinstance(block, Heading):
            lines += ["#" * block.level + " " + block.text, ""]
        elif isinstance(block, Bullets):
            lines += [f"- {line}" for line in block.lines] + [""]
        elif isinstance(block, TableBlock):
            files = ", ".join(f"[{p.name}]({_relative(p, out)})" for p in block.files)
            lines += [block.table.to_markdown(), f"Files: {files}", ""]
        elif isinstance(block, Images):
            for alt, path in block.images:
                lines += [f"![{alt}]({_relative(path, out)})", ""]
        elif isinstance(block, Links):
            lines += [f"- [{t}]({_relative(p, out)}){after}" for t, p, after in block.links]
            lines.append("")
    return "\n".join(lines)


def page_html(blocks: list[Block], out: Path, *, title: str = "drake-grasp report") -> str:
    """The page as one self-contained HTML file (pictures linked, not embedded).

    Laid out for phones too: a viewport meta tag, tables in horizontally scrolling boxes (their
    words never broken), figures as wide as the text.
    """
    body: list[str] = []
    for block in blocks:
        if isinstance(block, Heading):
            body.append(f"<h{block.level}>{html.escape(block.text)}</h{block.level}>")
        elif isinstance(block, Bullets):
            items = "".join(f"<li>{html.escape(line)}</li>" for line in block.lines)
            body.append(f"<ul>{items}</ul>")
        elif isinstance(block, TableBlock):
            files = ", ".join(
                f'<a href="{_relative(p, out)}">{html.escape(p.name)}</a>' for p in block.files
            )
            body += [table_html(block.table), f'<p class="files">Files: {files}</p>']
        elif isinstance(block, Images):
            for alt, path in block.images:
                src = _relative(path, out)
                body.append(
                    f'<figure><a href="{src}"><img src="{src}" alt="{html.escape(alt)}"></a>'
                    "</figure>"
                )
        elif isinstance(block, Links):
            items = "".join(
                f'<li><a href="{_relative(p, out)}">{html.escape(t)}</a>{html.escape(after)}</li>'
                for t, p, after in block.links
            )
            body.append(f"<ul>{items}</ul>")
    return _HTML_PAGE.format(title=html.escape(title), body="\n".join(body))


def table_html(table: Table) -> str:
    """A result table as an HTML ``<table>`` with its title, caption, legend and notes."""
    head = [html.escape(h) for h in table.label_headers]
    head += [html.escape(f"{c.header} {arrow(c.metric)}".strip()) for c in table.columns]
    rows = []
    for row in table.rows:
        cells = [f"<td>{html.escape(label)}</td>" for label in row.labels]
        for cell in row.cells:
            text = html.escape(cell.text(table.decimals))
            cells.append(f'<td class="num">{"<b>" + text + "</b>" if cell.bold else text}</td>')
        rows.append("<tr>" + "".join(cells) + "</tr>")
    notes = "".join(f"<li>{html.escape(n)}</li>" for n in table.notes)
    return (
        f"<h3>{html.escape(table.title)}</h3><p>{html.escape(table.caption)}</p>"
        '<div class="wide"><table><thead><tr>'
        + "".join(f"<th>{h}</th>" for h in head)
        + "</tr></thead><tbody>"
        + "".join(rows)
        + "</tbody></table></div>"
        f'<p class="legend">{html.escape(table.legend())}</p>'
        + (f'<ul class="notes">{notes}</ul>' if notes else "")
    )


_HTML_PAGE = """<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1"><title>{title}</title>
<style>
body {{ font-family: sans-serif; max-width: 1100px; margin: 1em auto; padding: 0 1em;
  line-height: 1.4; }}
/* Long file names in the text may break anywhere; table cells never do: a table wider than the
   screen scrolls in its .wide box instead. */
p, li, h1, h2, h3 {{ overflow-wrap: anywhere; }}
.wide {{ max-width: 100%; overflow-x: auto; }}
table {{ border-collapse: collapse; margin: 0.5em 0; }}
th, td {{ border-bottom: 1px solid #ccc; padding: 0.25em 0.7em; text-align: left;
  overflow-wrap: normal; }}
td.num {{ text-align: right; font-variant-numeric: tabular-nums; white-space: nowrap; }}
figure {{ margin: 1em 0; }}
img {{ max-width: 100%; height: auto; }}
.legend, .notes, .files {{ font-size: 0.85em; color: #444; }}
</style></head>
<body>
{body}
</body></html>
"""
