"""Issue 16 item 9: the retimed output carries its efforts and no '-0', and the summary gives peak
torques in N·m with their times and which limit binds along the path."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from rnecli.cli import main
from rnecli.io import read_trajectory_chunks
from rnecli.loaders import load_robot
from rnecli.retime import BINDING_THRESHOLD, RetimeOptions
from rnecli.run import retime_path
from rnecli.pipeline import TorqueOptions
from rnecli.trajectory import concatenate

DATA = Path(__file__).parent.parent / "sample_data"
ROBOT, PATH = DATA / "arm7.urdf", DATA / "arm7_path.csv"


def run_cli(*args):
    return CliRunner().invoke(main, [str(a) for a in args], catch_exceptions=False)


@pytest.fixture(scope="module")
def retimed(tmp_path_factory):
    out = tmp_path_factory.mktemp("retime") / "traj.csv"
    result = run_cli("retime", ROBOT, PATH, "-o", out, "--acceleration-limit", "20", "--effort-scale", "0.6",
                     "--plot", out.with_suffix(".png"))
    assert result.exit_code == 0, result.output
    return out, result.output


def test_retimed_csv_has_effort_columns_equal_to_the_torques_it_needs(retimed):
    out, _ = retimed
    header = out.read_text().split("\n", 1)[0].split(",")
    model = load_robot(ROBOT)
    assert header[-model.dof:] == [f"effort/{n}" for n in model.independent_names]
    read = concatenate(list(read_trajectory_chunks(out, joint_names=model.independent_names)))
    result = retime_path(model, PATH, TorqueOptions(), RetimeOptions(acceleration_limit=20.0, effort_scale=0.6))
    np.testing.assert_array_equal(read.effort, result.effort)


def test_retimed_csv_has_no_negative_zero(retimed):
    out, _ = retimed
    cells = [c for row in csv.reader(out.open()) for c in row]
    assert not [c for c in cells if c.startswith("-") and float(c) == 0.0]
    assert "0.0" in cells  # the rest at the ends is written as 0.0 (a float from any prefix)


def test_summary_gives_peak_torques_with_times_and_the_binding_limits(retimed):
    _, text = retimed
    assert "peak |τ|" in text and "N·m" in text
    lines = [line for line in text.splitlines() if line.strip().startswith("t ") and "path" in line]
    assert lines and any("torque of arm7_joint" in line for line in lines)
    assert any("velocity of arm7_joint" in line for line in lines)


def test_binding_stretches_tile_the_path_and_name_a_limit_that_binds():
    model = load_robot(ROBOT)
    result = retime_path(model, PATH, TorqueOptions(), RetimeOptions(acceleration_limit=20.0, effort_scale=0.6))
    stretches = result.binding
    assert stretches[0].t_start == 0.0 and stretches[-1].t_end == result.trajectory.time[-1]
    assert stretches[0].s_start == 0.0 and stretches[-1].s_end == pytest.approx(1.0, abs=1e-12)
    for before, after in zip(stretches, stretches[1:]):
        assert before.t_end == after.t_start and before.s_end == after.s_start
        assert (before.kind, before.joint) != (after.kind, after.joint)
    named = [b for b in stretches if b.kind is not None]
    assert {b.kind for b in named} >= {"velocity", "torque"}
    assert all(BINDING_THRESHOLD <= b.peak <= 1.0 + 1e-9 for b in named)
    # The peak torque and its time are the effort's.
    k = np.argmax(np.abs(result.effort), axis=0)
    np.testing.assert_array_equal(result.peak_effort, np.abs(result.effort).max(axis=0))
    np.testing.assert_array_equal(result.peak_effort_time, result.trajectory.time[k])


def test_retime_plot_is_written(retimed):
    out, _ = retimed
    assert out.with_suffix(".png").read_bytes()[:4] == b"\x89PNG"
