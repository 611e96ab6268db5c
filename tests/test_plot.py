"""Issue 16 item 6: ``--plot FILE.png|.svg|.html`` — a picture of the run without the Rerun viewer."""

from __future__ import annotations

import re
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from rnecli.cli import main
from rnecli.recording.plot import Envelope

DATA = Path(__file__).parent.parent / "sample_data"


def run_cli(*args):
    return CliRunner().invoke(main, [str(a) for a in args], catch_exceptions=False)


def test_png_is_written(tmp_path):
    out = tmp_path / "p.png"
    result = run_cli("torques", DATA / "planar_2link.urdf", DATA / "planar_2link_trajectory.csv", "-o",
                     tmp_path / "t.csv", "--plot", out, "-q")
    assert result.exit_code == 0, result.output
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_svg_marks_violations_only_when_a_limit_is_exceeded(tmp_path):
    """The SVG parses as XML; with --effort-margin 0.1 the arm's torques exceed 10 % of the limits
    and the violation marks are there (SVG group ids violations-effort-<joint>); with the default
    margin none is exceeded and there are none."""
    robot, trajectory = DATA / "arm7.urdf", DATA / "arm7_trajectory.csv"
    tight, loose = tmp_path / "tight.svg", tmp_path / "loose.svg"
    result = run_cli("torques", robot, trajectory, "-o", tmp_path / "a.csv", "--plot", tight, "-q",
                     "--effort-margin", "0.1")
    assert result.exit_code == 0, result.output
    ids = {e.get("id") for e in ET.parse(tight).iter() if e.get("id")}
    assert "violations-effort-arm7_joint2" in ids
    assert not any(i.startswith("violations-effort-arm7_joint1") for i in ids)  # peak 7.8 % < 10 %
    assert run_cli("torques", robot, trajectory, "-o", tmp_path / "b.csv", "--plot", loose, "-q").exit_code == 0
    ids = {e.get("id") for e in ET.parse(loose).iter() if e.get("id")}
    assert not any(i.startswith("violations-") for i in ids)


def test_html_is_one_self_contained_page_with_the_table(tmp_path):
    out = tmp_path / "report.html"
    result = run_cli("torques", DATA / "arm7.urdf", DATA / "arm7_trajectory.csv", "-o", tmp_path / "t.csv",
                     "--plot", out, "-q", "--effort-margin", "0.5", "--fail-on-limit")
    assert result.exit_code == 4, result.output  # the picture is still written
    text = out.read_text()
    assert text.startswith("<!DOCTYPE html>") and text.rstrip().endswith("</html>")
    # Nothing fetched from elsewhere: no URL anywhere, no src/href but the embedded image.
    sources = re.findall(r'(?:src|href)="([^"]*)"', text)
    assert not re.search(r"https?:|//[a-z]|url\(|@import", re.sub(r'"data:[^"]*"', '""', text))
    assert len(sources) == 1 and sources[0].startswith("data:image/png;base64,")
    import base64

    assert base64.b64decode(sources[0].split(",", 1)[1])[:4] == b"\x89PNG"
    assert "<table>" in text and "arm7_joint7" in text and "Limits exceeded" in text


def test_measured_effort_and_residual_are_drawn(tmp_path):
    """With measured effort in the input, the legend names measured and residual series."""
    import csv

    rows = list(csv.reader((DATA / "planar_2link_trajectory.csv").open()))
    header = rows[0] + ["effort/joint1", "effort/joint2"]
    body = [r + ["1.0", "-0.5"] for r in rows[1:]]
    trajectory = tmp_path / "measured.csv"
    trajectory.write_text("\n".join(",".join(r) for r in [header, *body]) + "\n")
    out = tmp_path / "p.svg"
    result = run_cli("torques", DATA / "planar_2link.urdf", trajectory, "-o", tmp_path / "t.csv", "--plot", out, "-q")
    assert result.exit_code == 0, result.output
    text = out.read_text()
    assert "measured" in text and "residual" in text


@pytest.mark.parametrize("name", ["p.pdf", "p"])
def test_unknown_picture_format_is_a_usage_error(tmp_path, name):
    result = run_cli("torques", DATA / "planar_2link.urdf", DATA / "planar_2link_trajectory.csv", "-o",
                     tmp_path / "t.csv", "--plot", tmp_path / name)
    assert result.exit_code == 2 and "--plot" in result.output
    assert list(tmp_path.iterdir()) == []


def test_the_plot_may_not_overwrite_an_input(tmp_path):
    robot = tmp_path / "r.urdf"
    robot.write_bytes((DATA / "planar_2link.urdf").read_bytes())
    result = run_cli("torques", robot, DATA / "planar_2link_trajectory.csv", "-o", tmp_path / "t.csv",
                     "--plot", tmp_path / "t.csv.html", "--report", tmp_path / "t.csv.html")
    assert result.exit_code == 2


def test_runs_without_plot_never_import_matplotlib(tmp_path):
    code = ("import sys; from rnecli.cli import main as group; main = group.main; "
            f"main(['torques', {str(DATA / 'planar_2link.urdf')!r}, {str(DATA / 'planar_2link_trajectory.csv')!r}, "
            f"'-o', {str(tmp_path / 't.csv')!r}, '-q'], standalone_mode=False); "
            "print('matplotlib' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip().splitlines()[-1] == "False"


def test_envelope_keeps_bounded_memory_and_the_extremes():
    """A million samples in chunks: at most 2·bins bins, every bin's min/max is the true one over
    its time span, and the global extremes survive exactly."""
    rng = np.random.default_rng(0)
    T, bins = 1_000_000, 500
    t = np.arange(T) * 1e-3
    values = np.column_stack([np.sin(t) + 0.01 * rng.standard_normal(T), rng.standard_normal(T)])
    envelope = Envelope(2, bins)
    for start in range(0, T, 65536):
        envelope.update(t[start:start + 65536], values[start:start + 65536])
    centres, lo, hi = envelope.series()
    assert envelope.lo.shape[0] <= 2 * bins and bins // 2 <= centres.size <= bins
    assert lo.min(axis=0) == pytest.approx(values.min(axis=0), abs=0) and np.array_equal(hi.max(axis=0),
                                                                                          values.max(axis=0))
    k = np.floor((t - t[0]) / envelope.width).astype(int)
    for b in (0, centres.size // 2, centres.size - 1):
        inside = values[k == b]
        assert np.array_equal(lo[b], inside.min(axis=0)) and np.array_equal(hi[b], inside.max(axis=0))


def test_short_runs_keep_every_sample():
    envelope = Envelope(1, 100)
    t = np.linspace(0, 1, 50)
    envelope.update(t, t[:, None] ** 2)
    centres, lo, hi = envelope.series()
    assert np.array_equal(centres, t) and np.array_equal(lo[:, 0], t**2) and np.array_equal(lo, hi)
