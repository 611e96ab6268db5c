"""rnecli excite: limits at every sample, rest at the pose at both ends, a much better conditioned
regressor than a random Fourier series under the same limits, and output that `torques` reads."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from click.testing import CliRunner

from rnecli.cli import main
from rnecli.excite import ExciteOptions, check_limits, excite
from rnecli.loaders import load_robot

ARM = Path(__file__).resolve().parents[1] / "sample_data" / "arm7.urdf"


def test_excitation_respects_limits_and_beats_a_random_series():
    model = load_robot(ARM)
    options = ExciteOptions(harmonics=4, period=6.0, duration=12.0, rate=50.0, acceleration_limit=4.0,
                            velocity_scale=0.8, starts=4, iterations=15, budget=3.0)
    result = excite(model, options)
    assert check_limits(model, result, options) == []
    idx = model.independent
    assert np.all(result.position.min(axis=0) >= model.lower[idx])
    assert np.all(np.abs(result.velocity).max(axis=0) <= 0.8 * model.velocity_limit[idx])
    assert np.all(np.abs(result.acceleration).max(axis=0) <= 4.0)
    pose = 0.5 * (model.lower[idx] + model.upper[idx])
    for k in (0, -1):  # at rest at the pose at both ends
        np.testing.assert_allclose(result.position[k], pose, atol=1e-12)
        np.testing.assert_allclose(result.velocity[k], 0.0, atol=1e-12)
        np.testing.assert_allclose(result.acceleration[k], 0.0, atol=1e-12)
    assert result.time[-1] == 12.0
    print("condition number", result.condition_number, "random", result.random_condition_number)
    assert result.condition_number * 2 < result.random_condition_number


def test_excite_cli_output_is_a_trajectory_torques_reads(tmp_path):
    out = tmp_path / "excitation.csv"
    runner = CliRunner()
    result = runner.invoke(main, ["excite", str(ARM), "-o", str(out), "--harmonics", "3", "--period", "4",
                                  "--rate", "25", "--acceleration-limit", "3", "--pose", "arm7_joint4=-1.5",
                                  "--budget", "2"])
    assert result.exit_code == 0, result.output
    assert "condition number" in result.output
    torques = tmp_path / "torques.csv"
    result = runner.invoke(main, ["torques", str(ARM), str(out), "-o", str(torques), "-q"])
    assert result.exit_code == 0, result.output
    assert torques.read_text().splitlines()[0].startswith("time,position/arm7_joint1")


def test_a_pose_outside_the_range_is_refused(tmp_path):
    result = CliRunner().invoke(main, ["excite", str(ARM), "-o", str(tmp_path / "x.csv"), "--acceleration-limit",
                                       "3", "--pose", "arm7_joint4=0.5", "--budget", "1"])
    assert result.exit_code == 3 and "--pose arm7_joint4" in result.output
    assert not (tmp_path / "x.csv").exists()
