"""One self-contained HTML page from the folders quadeso's commands write.

Each source is a folder written with ``--out`` (``reproduce``, ``compare``, ``analyze``,
``interpretations``, ``simulate``, ``summarize``...).  The page shows, per folder, its tables
(the ``.md`` files: pipe tables, headings and paragraphs), its figures (every ``.png``,
embedded as data URIs, so the page needs no other file, with the loading="lazy" off so that
printing shows them all) and its settings (every ``.json``
that carries a scenario or a quadeso version, shown folded), then the versions of quadeso and
the libraries that wrote the page.  A folder of ``quadeso analyze --controller`` (its
``margins.md`` or ``margins.json``) gets a section "Margins" with the margins table (from the
JSON when the table is missing), its Bode and Nyquist figures and its settings
(:func:`margins_section`).  The layout is one column that fits a phone's width;
wide tables scroll inside their box.

Tables are read as UTF-8 (by :func:`quadeso.scenario_file.read_text`, as every file quadeso
reads): a table that is not UTF-8 is refused with a ConfigError naming it, and so is a JSON
file nested deeper than :data:`quadeso.scenario_file.MAX_NESTING`.
"""

from __future__ import annotations

import base64
import html
import json
import platform
import re
from importlib import metadata
from pathlib import Path

from quadeso.errors import ConfigError

LIBRARIES = ("numpy", "numba", "scipy", "control", "matplotlib")
"""Libraries whose versions the page lists beside quadeso's."""

STYLE = """
body { font-family: system-ui, -apple-system, "Segoe UI", sans-serif; margin: 0 auto;
       max-width: 1100px; padding: 0 1rem 3rem; line-height: 1.45; color: #1d1d1f; }
h1 { font-size: 1.6rem; } h2 { border-bottom: 1px solid #ddd; padding-bottom: .2rem; }
.table { overflow-x: auto; margin: .8rem 0; }
table { border-collapse: collapse; font-size: .85rem; }
th, td { border: 1px solid #ccc; padding: .2rem .45rem; text-align: right; white-space: nowrap; }
th { background: #f3f3f3; } td:first-child, th:first-child { text-align: left; }
figure { margin: 1rem 0; } img { max-width: 100%; height: auto; border: 1px solid #eee; }
figcaption { font-size: .8rem; color: #555; }
pre { overflow-x: auto; background: #f7f7f7; padding: .6rem; font-size: .8rem; }
details { margin: .6rem 0; } summary { cursor: pointer; }
#broken { display: none; background: #fee; border: 1px solid #c00; padding: .5rem; }
"""

CHECK_IMAGES = """
window.addEventListener("load", function () {
  var imgs = document.images, bad = 0;
  for (var i = 0; i < imgs.length; i++) {
    if (!imgs[i].complete || imgs[i].naturalWidth === 0) { bad++; }
  }
  document.body.setAttribute("data-images", String(imgs.length));
  document.body.setAttribute("data-broken", String(bad));
  if (bad > 0) {
    var note = document.getElementById("broken");
    note.textContent = bad + " of " + imgs.length + " figures could not be shown.";
    note.style.display = "block";
  }
});
"""
"""Marks the page with the number of figures and of those that failed to decode, and says so
on the page when one did."""


def _inline(text: str) -> str:
    """Escape ``text`` and render **bold** and `code`."""
    out = html.escape(text)
    out = re.sub(r"\*\*(.+?)\*\*", r"<strong>\1</strong>", out)
    return re.sub(r"`([^`]+)`", r"<code>\1</code>", out)


def _cells(line: str) -> list[str]:
    body = line.strip().strip("|")
    return [c.strip().replace("\\|", "|") for c in re.split(r"(?<!\\)\|", body)]


def markdown_to_html(text: str) -> str:
    """HTML of the markdown quadeso's ``.md`` files use.

    Pipe tables, headings (``#`` lines and lines that are all bold), fenced code, paragraphs.
    """
    out: list[str] = []
    lines = text.splitlines()
    i = 0
    while i < len(lines):
        line = lines[i]
        if line.startswith("```"):
            j = i + 1
            while j < len(lines) and not lines[j].startswith("```"):
                j += 1
            out.append(f"<pre>{html.escape(chr(10).join(lines[i + 1:j]))}</pre>")
            i = j + 1
            continue
        if line.startswith("|") and i + 1 < len(lines) and re.match(r"^\|[\s|:-]+\|?$",
                                                                    lines[i + 1]):
            head = "".join(f"<th>{_inline(c)}</th>" for c in _cells(line))
            rows = []
            i += 2
            while i < len(lines) and lines[i].startswith("|"):
                rows.append("<tr>" + "".join(f"<td>{_inline(c)}</td>"
                                             for c in _cells(lines[i])) + "</tr>")
                i += 1
            out.append(f'<div class="table"><table><thead><tr>{head}</tr></thead>'
                       f'<tbody>{"".join(rows)}</tbody></table></div>')
            continue
        stripped = line.strip()
        if stripped.startswith("#"):
            level = min(len(stripped) - len(stripped.lstrip("#")) + 2, 6)
            out.append(f"<h{level}>{_inline(stripped.lstrip('#').strip())}</h{level}>")
        elif re.fullmatch(r"\*\*.+\*\*", stripped):
            out.append(f"<h3>{_inline(stripped[2:-2])}</h3>")
        elif stripped:
            out.append(f"<p>{_inline(stripped)}</p>")
        i += 1
    return "\n".join(out)


def _settings(path: Path) -> str | None:
    """A folded block with the scenario(s) and version a JSON result carries, if any.

    A JSON file that cannot be read or parsed carries none and is left out; one nested deeper
    than :data:`quadeso.scenario_file.MAX_NESTING` is refused (ConfigError), as every reader
    of quadeso refuses it.
    """
    from quadeso.scenario_file import check_nesting, read_text

    try:
        text = read_text(path, "JSON file", limit=None)
    except ConfigError:  # unreadable or not UTF-8: no settings of quadeso's
        return None
    check_nesting(text, str(path), "json")
    try:
        data = json.loads(text)
    except ValueError:
        return None
    if not isinstance(data, dict):
        return None
    keep = {k: data[k] for k in ("quadeso_version", "version", "scenario", "scenarios", "base")
            if k in data}
    if not keep:
        return None
    text = html.escape(json.dumps(keep, indent=1, sort_keys=True)[:200_000])
    return (f"<details><summary>settings and version in {html.escape(path.name)}</summary>"
            f"<pre>{text}</pre></details>")


def _figure(path: Path) -> str:
    data = base64.b64encode(path.read_bytes()).decode("ascii")
    name = html.escape(path.name)
    return (f'<figure><img src="data:image/png;base64,{data}" alt="{name}">'
            f"<figcaption>{name}</figcaption></figure>")


def margins_section(files: list[Path]) -> tuple[str | None, set[Path]]:
    """The section "Margins" of a folder's files, and the files it shows.

    (None, set()) when the folder holds neither ``margins.md`` nor ``margins.json`` (the
    files of :func:`quadeso.margin_analysis.write_margins`).  The section shows the table,
    the figures of :data:`quadeso.margin_analysis.MARGIN_FIGURES` that are there, and the
    settings of ``margins.json``.
    """
    from quadeso.margin_analysis import (
        MARGIN_FIGURES,
        MARGIN_JSON,
        MARGIN_TABLE,
        markdown_of_record,
    )
    from quadeso.scenario_file import check_nesting, read_text

    by_name = {p.name: p for p in files}
    table, record = by_name.get(MARGIN_TABLE), by_name.get(MARGIN_JSON)
    if table is None and record is None:
        return None, set()
    body = ['<section class="margins"><h3>Margins</h3>']
    if table is not None:
        body.append(markdown_to_html(read_text(table, "table (.md)", limit=None)))
    else:
        text = read_text(record, "JSON file", limit=None)
        check_nesting(text, str(record), "json")
        try:
            body.append(markdown_to_html(markdown_of_record(json.loads(text))))
        except (ValueError, KeyError, TypeError, AttributeError):
            body.append(f"<p>{html.escape(record.name)} holds no margins table of "
                        f"quadeso's</p>")
    shown = {p for p in (table, record) if p is not None}
    for name in MARGIN_FIGURES:
        if name in by_name:
            body.append(_figure(by_name[name]))
            shown.add(by_name[name])
    if record is not None:
        settings = _settings(record)
        if settings:
            body.append(settings)
    body.append("</section>")
    return "".join(body), shown


def versions() -> dict[str, str]:
    """quadeso's, the libraries' and Python's versions, and the platform."""
    import quadeso

    out = {"quadeso": quadeso.__version__, "python": platform.python_version(),
           "platform": platform.platform()}
    for lib in LIBRARIES:
        try:
            out[lib] = metadata.version("control" if lib == "control" else lib)
        except metadata.PackageNotFoundError:
            out[lib] = "not installed"
    return out


def build_report(sources: list[Path], title: str = "quadeso report") -> str:
    """The HTML page of the result folders ``sources`` (see the module)."""
    from quadeso.scenario_file import read_text

    if not sources:
        raise ConfigError("report: give at least one result folder")
    parts = []
    for src in sources:
        src = Path(src)
        if not src.is_dir():
            raise ConfigError(f"report: {str(src)!r} is not a folder of results (write one with "
                              f"a command's --out DIR)")
        files = sorted(p for p in src.iterdir() if p.is_file())
        margins, shown = margins_section(files)
        files = [p for p in files if p not in shown]
        tables = [p for p in files if p.suffix == ".md"]
        figures = [p for p in files if p.suffix == ".png"]
        if not tables and not figures and margins is None:
            raise ConfigError(f"report: {str(src)!r} has no tables (.md) or figures (.png)")
        body = [f"<h2>{html.escape(src.name)}</h2>"]
        body += [markdown_to_html(read_text(p, "table (.md)", limit=None)) for p in tables]
        body += [_figure(p) for p in figures]
        body += [margins] if margins is not None else []
        body += [s for s in (_settings(p) for p in files if p.suffix == ".json") if s]
        parts.append(f"<section>{''.join(body)}</section>")
    rows = "".join(f"<tr><td>{html.escape(k)}</td><td>{html.escape(v)}</td></tr>"
                   for k, v in versions().items())
    return (f'<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">'
            f'<meta name="viewport" content="width=device-width, initial-scale=1">'
            f"<title>{html.escape(title)}</title><style>{STYLE}</style>"
            f"<script>{CHECK_IMAGES}</script></head><body>"
            f'<h1>{html.escape(title)}</h1><p id="broken"></p>{"".join(parts)}'
            f'<h2>Versions</h2><div class="table"><table><tbody>{rows}</tbody></table></div>'
            f"</body></html>\n")


__all__ = ["build_report", "margins_section", "markdown_to_html", "versions"]
