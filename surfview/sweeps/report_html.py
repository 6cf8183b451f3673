"""``index.html``: a sweep's report as one page that any browser opens offline.

:func:`write_index` gathers what :func:`surfview.sweeps.report.build_report` wrote into the
sweep's folder -- the Markdown tables (``table1.md``, ``comparison.md``, ``spheric2.md``), the
figures (``.png``) and ``runs.csv`` -- into one HTML page beside them, styled by the project's
``static/report.css`` (inlined, so the page is whole on its own; a copy of the package without
that folder gets the page unstyled). The figures are linked by their file names, so the folder
can be moved or zipped as it is. Only the Markdown that the report writes is understood:
headings, tables, lists, paragraphs, ``**bold**`` and ```code```.
"""

from __future__ import annotations

import csv
import html
import re
from pathlib import Path

from ..files import write_text_atomic

STYLE_SHEET = Path(__file__).resolve().parents[2] / "static" / "report.css"
TABLES = ("table1.md", "comparison.md", "spheric2.md")
FIGURES = ("fig5.png", "error_vs_runtime.png", "resolution.png", "stability_map.png",
           "spheric2-pressure.png",
           "spheric2-heights.png")


def _inline(text: str) -> str:
    """Escape ``text`` and turn ``**bold**`` and ```code``` into their tags."""
    text = html.escape(text, quote=False)
    text = re.sub(r"\*\*(.+?)\*\*", r"<strong>\1</strong>", text)
    return re.sub(r"`([^`]+)`", r"<code>\1</code>", text)


def _cells(line: str) -> list[str]:
    return [cell.strip() for cell in line.strip().strip("|").split("|")]


def markdown_to_html(text: str) -> str:
    """The report's Markdown as HTML (see the module docstring for what is understood)."""
    out: list[str] = []
    paragraph: list[str] = []
    lines = text.splitlines()

    def close_paragraph() -> None:
        if paragraph:
            out.append(f"<p>{_inline(' '.join(paragraph))}</p>")
            paragraph.clear()

    i = 0
    while i < len(lines):
        line = lines[i]
        heading = re.match(r"(#{1,4})\s+(.*)", line)
        if heading:
            close_paragraph()
            level = len(heading.group(1)) + 1  # the page's own title is the h1
            out.append(f"<h{level}>{_inline(heading.group(2))}</h{level}>")
        elif line.lstrip().startswith("|"):
            close_paragraph()
            rows = []
            while i < len(lines) and lines[i].lstrip().startswith("|"):
                rows.append(_cells(lines[i]))
                i += 1
            body = [r for r in rows[1:] if not all(re.fullmatch(r":?-+:?", c) for c in r)]
            head = "".join(f"<th>{_inline(c)}</th>" for c in rows[0])
            cells = "".join("<tr>" + "".join(f"<td>{_inline(c)}</td>" for c in r) + "</tr>"
                            for r in body)
            out.append(f"<table><thead><tr>{head}</tr></thead><tbody>{cells}</tbody></table>")
            continue
        elif line.startswith("- "):
            close_paragraph()
            items = []
            while i < len(lines) and lines[i].startswith("- "):
                item = [lines[i][2:]]
                i += 1
                while i < len(lines) and lines[i].startswith("  ") and lines[i].strip():
                    item.append(lines[i].strip())
                    i += 1
                items.append(f"<li>{_inline(' '.join(item))}</li>")
            out.append("<ul>" + "".join(items) + "</ul>")
            continue
        elif not line.strip():
            close_paragraph()
        else:
            paragraph.append(line.strip())
        i += 1
    close_paragraph()
    return "\n".join(out)


def _runs_table(path: Path) -> str:
    with open(path, newline="", encoding="utf-8") as fh:
        rows = list(csv.reader(fh))
    if not rows:
        return ""
    head = "".join(f"<th>{html.escape(c)}</th>" for c in rows[0])
    body = "".join("<tr>" + "".join(f"<td>{html.escape(c)}</td>" for c in r) + "</tr>"
                   for r in rows[1:])
    return (f'<h2>Every run (<a href="runs.csv">runs.csv</a>)</h2>'
            f'<div class="wide"><table><thead><tr>{head}</tr></thead>'
            f"<tbody>{body}</tbody></table></div>")


def write_index(out: Path, title: str) -> Path:
    """Write ``out/index.html`` from the report files in ``out``; returns its path."""
    out = Path(out)
    parts = []
    for name in TABLES:
        if (out / name).exists():
            parts.append(f'<section id="{name[:-3]}">'
                         f"{markdown_to_html((out / name).read_text(encoding='utf-8'))}"
                         f'<p class="source"><a href="{name}">{name}</a></p></section>')
    for name in FIGURES:
        if (out / name).exists():
            parts.append(f'<figure><a href="{name}"><img src="{name}" alt="{name}"></a>'
                         f"<figcaption>{name}</figcaption></figure>")
    if (out / "runs.csv").exists():
        parts.append(f"<section>{_runs_table(out / 'runs.csv')}</section>")
    style = (STYLE_SHEET.read_text(encoding="utf-8") if STYLE_SHEET.exists()
             else "/* static/report.css is not in this copy of surfview */")
    page = ("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
            f"<title>{html.escape(title)}</title><style>\n{style}</style></head>\n"
            f"<body><h1>{html.escape(title)}</h1>\n" + "\n".join(parts) + "\n</body></html>\n")
    path = out / "index.html"
    write_text_atomic(path, page)
    return path
