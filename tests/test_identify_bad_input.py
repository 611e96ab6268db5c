"""rnecli identify on bad input: each case is one clear line (naming the file or option and what cannot be
identified), the bad-input status 3, and nothing written — logs without measured effort, --only naming a
link the robot does not have, a joint that never moves (rank-deficient data), a link fixed to the base."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from rnecli.cli import main
from rnecli.dynamics import inverse_dynamics
from rnecli.loaders import load_robot

ARM = Path(__file__).resolve().parents[1] / "sample_data" / "arm7.urdf"
RATE = 100.0


def write(path, names, t, q, qd, qdd, effort=None):
    columns = {"time": t}
    series = [("position", q), ("velocity", qd), ("acceleration", qdd)] + ([("effort", effort)] if effort is not None
                                                                          else [])
    for quantity, values in series:
        columns.update({f"{quantity}/{n}": values[:, j] for j, n in enumerate(names)})
    np.savetxt(path, np.column_stack(list(columns.values())), delimiter=",", header=",".join(columns), comments="",
               fmt="%.17g")


def motion(model, still=None, duration=20.0):
    rng = np.random.default_rng(3)
    t = np.arange(int(duration * RATE)) / RATE
    lower, upper = model.lower[model.independent], model.upper[model.independent]
    w = 2 * np.pi * 0.1 * np.arange(1, 6)
    a, b = rng.normal(size=(2, model.dof, 5)) / np.arange(1, 6)
    s, c = np.sin(np.outer(t, w)), np.cos(np.outer(t, w))
    q, qd, qdd = s @ a.T + c @ b.T, (c * w) @ a.T - (s * w) @ b.T, -(s * w**2) @ a.T - (c * w**2) @ b.T
    k = np.abs(q).max(axis=0) / (0.4 * (upper - lower))
    q, qd, qdd = q / k + 0.5 * (lower + upper), qd / k, qdd / k
    if still is not None:
        q[:, still], qd[:, still], qdd[:, still] = 0.3, 0.0, 0.0
    tau = inverse_dynamics(model, q, qd, qdd).tau + rng.normal(size=q.shape) * 0.02
    return t, q, qd, qdd, tau


def one_line(result) -> str:
    lines = [line for line in result.output.splitlines() if line.strip()]
    assert len(lines) == 1, result.output
    return lines[0]


@pytest.fixture(scope="module")
def model():
    return load_robot(ARM)


def test_no_measured_effort(model, tmp_path):
    t, q, qd, qdd, _ = motion(model)
    log = tmp_path / "no_effort.csv"
    write(log, model.independent_names, t, q, qd, qdd)
    out = tmp_path / "x.toml"
    result = CliRunner().invoke(main, ["identify", str(ARM), str(log), "-o", str(out)])
    assert result.exit_code == 3
    line = one_line(result)
    assert "no_effort.csv" in line and "measured effort" in line and "effort/<joint>" in line
    assert not out.exists()


@pytest.mark.parametrize("flag, link, expected", [("--only", "no_such_tool", "no such link"),
                                                  ("--fix", "no_such_link", "no such link"),
                                                  ("--only", "arm7_link0", "fixed to the base")])
def test_a_link_that_cannot_be_identified(model, tmp_path, flag, link, expected):
    t, q, qd, qdd, tau = motion(model, duration=3.0)
    log = tmp_path / "log.csv"
    write(log, model.independent_names, t, q, qd, qdd, tau)
    out = tmp_path / "x.toml"
    result = CliRunner().invoke(main, ["identify", str(ARM), str(log), "-o", str(out), flag, link])
    assert result.exit_code == 3, result.output
    line = one_line(result)
    assert f"{flag} {link}" in line and expected in line
    assert not out.exists()


def test_a_joint_that_never_moves(model, tmp_path):
    t, q, qd, qdd, tau = motion(model, still=2)
    log = tmp_path / "still.csv"
    write(log, model.independent_names, t, q, qd, qdd, tau)
    out, report = tmp_path / "x.toml", tmp_path / "x.json"
    result = CliRunner().invoke(main, ["identify", str(ARM), str(log), "-o", str(out), "--report", str(report)])
    assert result.exit_code == 3, result.output
    line = one_line(result)
    joint = model.independent_names[2]
    assert "rank-deficient" in line and f"'{joint}' never move" in line and "not identifiable:" in line
    assert "--fix" in line  # what to do about it
    assert not out.exists() and not report.exists()
