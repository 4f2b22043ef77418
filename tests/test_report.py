"""The HTML report: its markdown subset, its embedded figures and settings, and a real browser.

The browser test loads the page in headless Chromium (Debian's ``chromium``; skipped when it is
not installed), checks that the console stays silent and every figure decodes, and keeps a
phone-width screenshot next to the page.
"""

from __future__ import annotations

import base64
import json
import re
import shutil
import subprocess
from pathlib import Path

import pytest

import quadeso
from quadeso.cli import main
from quadeso.errors import ConfigError
from quadeso.report import build_report, markdown_to_html

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")


def test_pipe_table_headings_and_code_become_html():
    text = ("**hover**\n\n| rank | a \\| b |\n|---|---|\n| 1 | <x> |\n| 2 | `y` |\n\n"
            "```\nTable I\n```\nplain & text")
    out = markdown_to_html(text)
    assert "<h3>hover</h3>" in out
    assert "<th>rank</th><th>a | b</th>" in out
    assert "<td>&lt;x&gt;</td>" in out and "<td><code>y</code></td>" in out
    assert "<pre>Table I</pre>" in out and "<p>plain &amp; text</p>" in out
    assert out.count("<tr>") == 3


@pytest.fixture(scope="module")
def results(tmp_path_factory):
    """A folder as `quadeso analyze --out` writes it (tables, figures, JSON)."""
    folder = tmp_path_factory.mktemp("analysis")
    assert main(["analyze", "--out", str(folder)]) == 0
    return folder


def test_report_embeds_every_figure_and_table(results, tmp_path):
    (results / "run.json").write_text(json.dumps({"quadeso_version": quadeso.__version__,
                                                  "scenario": {"dt": 0.005}}))
    page = build_report([results], "t")
    pngs = sorted(p.name for p in results.glob("*.png"))
    images = re.findall(r'<img src="data:image/png;base64,([^"]+)" alt="([^"]+)"', page)
    assert sorted(alt for _, alt in images) == pngs
    for data, alt in images:
        assert base64.b64decode(data) == (results / alt).read_bytes()
    assert page.count("<table>") >= 2  # the trade-off table and the versions
    assert "settings and version in run.json" in page and "0.005" in page
    assert f"<td>quadeso</td><td>{quadeso.__version__}</td>" in page
    assert 'name="viewport"' in page


def test_report_refuses_what_is_not_a_result_folder(tmp_path):
    with pytest.raises(ConfigError, match="not a folder"):
        build_report([tmp_path / "missing"])
    with pytest.raises(ConfigError, match="no tables"):
        build_report([tmp_path])
    assert main(["report", str(tmp_path / "missing"), "--out", str(tmp_path / "r.html")]) == 2


@pytest.mark.skipif(CHROMIUM is None, reason="headless Chromium is not installed "
                    "(Debian: apt-get install chromium)")
def test_report_loads_in_headless_chromium_without_errors(results, tmp_path):
    html_path = tmp_path / "report.html"
    assert main(["report", str(results), "--out", str(html_path)]) == 0
    url = html_path.resolve().as_uri()
    flags = [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--hide-scrollbars"]
    dom = subprocess.run([*flags, "--dump-dom", "--virtual-time-budget=5000",
                          "--enable-logging=stderr", "--v=0", url],
                         capture_output=True, text=True, timeout=120)
    assert dom.returncode == 0, dom.stderr[-2000:]
    console = [line for line in dom.stderr.splitlines() if ":CONSOLE" in line]
    assert console == []
    body = re.search(r"<body([^>]*)>", dom.stdout).group(1)
    n = len(list(results.glob("*.png")))
    assert f'data-images="{n}"' in body and 'data-broken="0"' in body
    shot = tmp_path / "report_phone.png"
    done = subprocess.run([*flags, "--window-size=390,3000", f"--screenshot={shot}", url],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr[-2000:]
    assert shot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and shot.stat().st_size > 10_000


def test_the_page_marks_a_figure_that_cannot_be_decoded(results, tmp_path):
    # The check the browser test reads is in the page itself: a broken figure is counted.
    page = build_report([results])
    broken = re.sub(r'src="data:image/png;base64,[^"]{40}', 'src="data:image/png;base64,AAAA',
                    page, count=1)
    assert broken != page
    if CHROMIUM is None:
        pytest.skip("headless Chromium is not installed")
    path = tmp_path / "broken.html"
    path.write_text(broken)
    dom = subprocess.run([CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu",
                          "--dump-dom", "--virtual-time-budget=5000", path.resolve().as_uri()],
                         capture_output=True, text=True, timeout=120)
    assert 'data-broken="1"' in dom.stdout
    assert "figures could not be shown" in dom.stdout


def test_report_is_written_where_asked(results, tmp_path):
    out = tmp_path / "sub.html"
    assert main(["report", str(results), "--out", str(out), "--title", "My study"]) == 0
    assert "<title>My study</title>" in out.read_text()
    assert Path(out).stat().st_size > 10_000


def _one_line_refusal(argv, capsys, words, folder):
    """``quadeso ARGV`` exits 2 with one line on stderr holding ``words``, and writes nothing."""
    before = sorted(folder.rglob("*"))
    assert main(argv) == 2
    out, err = capsys.readouterr()
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("quadeso report: error: "), err
    assert all(w in lines[0] for w in words), lines[0]
    assert out == "" and "Traceback" not in err
    assert sorted(folder.rglob("*")) == before


def test_a_table_that_is_not_utf8_is_refused_naming_it(tmp_path, capsys):
    folder = tmp_path / "results"
    folder.mkdir()
    table = folder / "table.md"
    table.write_bytes("| a |\n|---|\n| café |\n".encode("latin-1"))
    message = f"{table}: not UTF-8 text (invalid continuation byte at byte 17)"
    with pytest.raises(ConfigError, match=re.escape(message)):
        build_report([folder])
    _one_line_refusal(["report", str(folder), "--out", str(tmp_path / "r.html")], capsys,
                      [message, "save the table (.md) as UTF-8"], tmp_path)


def test_a_deeply_nested_json_is_refused_in_one_line(tmp_path, capsys):
    folder = tmp_path / "results"
    folder.mkdir()
    (folder / "table.md").write_text("| a |\n|---|\n| 1 |\n")
    deep = folder / "deep.json"
    deep.write_text('{"scenario": ' + '{"a": ' * 100_000 + "1" + "}" * 100_000 + "}")
    with pytest.raises(ConfigError, match=rf"^{re.escape(str(deep))}:1: nested deeper than 32"):
        build_report([folder])
    _one_line_refusal(["report", str(folder), "--out", str(tmp_path / "r.html")], capsys,
                      [f"{deep}:1: nested deeper than 32", "MAX_NESTING"], tmp_path)


def test_a_bom_is_skipped_and_json_that_carries_no_settings_is_left_out(tmp_path):
    folder = tmp_path / "results"
    folder.mkdir()
    (folder / "table.md").write_bytes(b"\xef\xbb\xbf# Title\n\n| a |\n|---|\n| 1 |\n")
    (folder / "run.json").write_bytes(b"\xef\xbb\xbf" + json.dumps(
        {"quadeso_version": quadeso.__version__, "scenario": {"dt": 0.005}}).encode())
    (folder / "broken.json").write_text('{"scenario": ')  # not JSON: not settings
    (folder / "latin.json").write_bytes('{"x": "café"}'.encode("latin-1"))  # nor this
    page = build_report([folder])
    assert "<h3>Title</h3>" in page and "\ufeff" not in page
    assert "settings and version in run.json" in page
    assert "broken.json" not in page and "latin.json" not in page
