"""What a reader of `symexp report` sees: report.html in a browser at 1400 px (headless Chromium where one is
installed, and always an HTML parser), every image and link resolving, one readable name per metric, the
figures' titles, legends and axis labels, and a rerun into the same folder that removes its own stale files."""

from __future__ import annotations

import base64
import csv
import json
import re
import shutil
import subprocess
from html.parser import HTMLParser
from pathlib import Path

import cv2
import numpy as np
import pytest
from click.testing import CliRunner

from symexp_cli.cli import main
from symexp_cli.experiments.figures import comparison_figure, coverage_figure, synthesis_figure
from symexp_cli.experiments.results import collect

REPO = Path(__file__).resolve().parents[1]
ROOMS = REPO / "maps/arena_rooms/arena_rooms.yaml"
DUO = REPO / "configs/teams/duo.yaml"
WIDTH = 1400
BROWSERS = ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable")


def run(*args):
    return CliRunner().invoke(main, [str(a) for a in args])


@pytest.fixture(scope="module")
def episodes(tmp_path_factory):
    """Two short frontier episodes on arena_rooms: one cut off by max_time, one with its animation."""
    root = tmp_path_factory.mktemp("page")
    out = []
    for seed, max_time in ((1, 8), (2, 10)):
        ep = root / f"ep{seed}"
        res = run("simulate", ROOMS, "--team", DUO, "--planner", "frontier", "--seed", seed, "--max-time", max_time,
                  "-o", ep, "-q")
        assert res.exit_code == 0, res.output
        out.append(ep)
    assert run("animate", out[1], "-o", out[1] / "episode.gif", "--max-frames", "2", "-q").exit_code == 0
    return out


class Page(HTMLParser):
    """Every img src, every a href, and the classes of the elements around each table."""

    def __init__(self):
        super().__init__()
        self.images, self.links, self.tables, self.stack, self.style = [], [], [], [], ""
        self._in_style = False

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if tag == "img":
            self.images.append(a.get("src", ""))
        elif tag == "a":
            self.links.append(a.get("href", ""))
        elif tag == "table":
            self.tables.append([cls for _, cls in self.stack])
        elif tag == "style":
            self._in_style = True
        if tag not in ("img", "br", "meta"):
            self.stack.append((tag, a.get("class", "")))

    def handle_endtag(self, tag):
        if tag == "style":
            self._in_style = False
        while self.stack:
            if self.stack.pop()[0] == tag:
                break

    def handle_data(self, data):
        if self._in_style:
            self.style += data


PROBE = """<script>
window.addEventListener('load', () => {
  const vw = window.innerWidth, out = {viewport: vw, page: document.documentElement.scrollWidth};
  out.tables = [...document.querySelectorAll('table')].map(t => {
    const box = t.parentElement.getBoundingClientRect();
    return {right: box.right, scroll: t.parentElement.scrollWidth > t.parentElement.clientWidth};
  });
  out.images = [...document.images].map(i => ({ok: i.complete && i.naturalWidth > 0, right: i.getBoundingClientRect().right}));
  const pre = document.createElement('pre'); pre.id = 'probe'; pre.textContent = JSON.stringify(out);
  document.body.appendChild(pre);
});
</script></body>"""


def browser_layout(page: Path):
    """What headless Chromium lays out at 1400 x 1000 (None where no Chromium is installed)."""
    exe = next((shutil.which(b) for b in BROWSERS if shutil.which(b)), None)
    if exe is None:
        return None
    probe = page.with_name("probe.html")
    probe.write_text(page.read_text().replace("</body>", PROBE))
    try:
        dom = subprocess.run([exe, "--headless", "--no-sandbox", "--disable-gpu", "--hide-scrollbars",
                              f"--window-size={WIDTH},1000", "--virtual-time-budget=10000", "--dump-dom",
                              probe.as_uri()], capture_output=True, text=True, timeout=120).stdout
    finally:
        probe.unlink()
    found = re.search(r'<pre id="probe">(.*?)</pre>', dom, flags=re.S)
    assert found, dom[-2000:]
    return json.loads(found.group(1).replace("&quot;", '"'))


def test_report_html_resolves_and_fits_1400_px(tmp_path, episodes):
    out = tmp_path / "report"
    res = run("report", *episodes, "-o", out)
    assert res.exit_code == 0, res.output
    assert f"wrote {out}/report.html" in res.stderr
    page = Page()
    page.feed((out / "report.html").read_text())
    assert page.images and page.links
    for src in page.images:  # embedded figures and thumbnails decode as pictures
        assert src.startswith("data:image/png;base64,"), src[:40]
        img = cv2.imdecode(np.frombuffer(base64.b64decode(src.split(",", 1)[1]), np.uint8), cv2.IMREAD_COLOR)
        assert img is not None and img.shape[1] <= 2000
    for href in page.links:  # full pictures and animations beside the page
        assert not re.match(r"^[a-z]+:", href) and (out / href).is_file(), href
    assert sum(h.endswith(".gif") for h in page.links) == 1
    thumbs = [h for h in page.links if h.endswith(".png")]
    assert len(set(thumbs)) == 2 and all(cv2.imread(str(out / h)).shape[1] > 640 for h in thumbs)
    assert all("scroll" in classes for classes in page.tables), page.tables  # wide tables scroll in their box
    assert re.search(r"\.scroll\{overflow-x:auto", page.style) and "max-width:1200px" in page.style
    layout = browser_layout(out / "report.html")
    if layout is not None:  # the same page as a browser lays it out
        assert layout["viewport"] == WIDTH and layout["page"] <= WIDTH, layout
        assert all(t["right"] <= WIDTH for t in layout["tables"]) and layout["tables"]
        assert all(i["ok"] and i["right"] <= WIDTH for i in layout["images"]) and layout["images"]


def test_one_readable_name_per_metric(tmp_path, episodes):
    out = tmp_path / "report"
    assert run("report", *episodes, "-o", out).exit_code == 0
    with open(out / "summary.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert "path_length_total_m" in rows[0] and "path_length_m_total" not in rows[0]
    assert "synthesis_s_total" not in rows[0] and "planning_s_total" in rows[0]  # baselines synthesize nothing
    md = (out / "report.md").read_text()
    for key in ("exploration_time_s", "explored_fraction", "path_length_total_m", "robot_robot_collisions"):
        assert key not in md, key
    header = next(line for line in md.splitlines() if line.startswith("| arena | planner | episodes | partial"))
    assert "| exploration time [s] |" in header and "| explored [%] |" in header
    row = md.splitlines()[md.splitlines().index(header) + 2]
    explored = row.split(" | ")[header.split(" | ").index("explored [%]")]
    assert float(explored.split()[0]) > 50  # a percentage, not a fraction
    assert "## Episodes\n\n### Episodes on arena_rooms" in md  # no empty heading


def test_report_figures_titles_legends_and_axes(episodes):
    records, _ = collect(episodes)
    fig = comparison_figure(records)
    axes = fig.get_axes()
    assert [a.get_title() for a in axes] == ["(a) exploration time", "(b) robot-robot collisions",
                                            "(c) robot-obstacle collisions"]
    assert [a.get_ylabel() for a in axes] == ["exploration time [s]", "contacts per episode", "contacts per episode"]
    assert all(a.get_xlabel() == "arena" for a in axes)
    labels = [t.get_text() for t in fig.legends[0].get_texts()]
    assert labels[:2] == ["frontier", "an episode"] and labels[2] == "cut off (max_time): a lower bound"
    assert not any(c.__class__.__name__ == "ErrorbarContainer" for a in axes for c in a.containers) or \
        len(records) > 1
    cov = coverage_figure(records).get_axes()[0]
    assert (cov.get_xlabel(), cov.get_ylabel()) == ("simulated time [s]", "explored free area [%]")
    assert cov.get_title() == "arena_rooms" and cov.get_legend().get_texts()[0].get_text() == "frontier (n=2)"
    assert synthesis_figure(records) is None  # no synthesis to show for the baselines


def test_a_rerun_writes_exactly_its_files_and_removes_its_stale_ones(tmp_path, episodes):
    out = tmp_path / "report"
    assert run("report", *episodes, "-o", out).exit_code == 0
    (out / "notes.txt").write_text("mine")
    again = run("report", episodes[0], "-o", out)
    assert again.exit_code == 2 and "--overwrite" in again.stderr
    res = run("report", episodes[0], "-o", out, "--overwrite", "--json")
    assert res.exit_code == 0, res.output
    removed = json.loads(res.stdout)["removed"]
    assert sorted(removed) == ["episodes/ep2.gif", "episodes/ep2.png", "episodes/ep2.thumb.png"]
    manifest = json.loads((out / "report.json").read_text())["files"]
    present = sorted(p.relative_to(out).as_posix() for p in out.rglob("*") if p.is_file())
    assert present == sorted([*manifest, "notes.txt"])  # exactly the report's files, and the user's note
    assert (out / "notes.txt").read_text() == "mine"
