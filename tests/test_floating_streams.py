"""A floating base and measured loads through every stream (issue 12, the remaining items): the
default chunk length scaled to the run's width (memory), /tf with the base's pose in an MCAP result,
Parquet/Feather inputs with base/… and wrench/… columns, base and wrench topics from ROS bags."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from rnecli.loaders import load_robot

DATA = Path(__file__).resolve().parent / "data" / "floating"
ROOT = Path(__file__).resolve().parents[1]


# ----- the default chunk length ----------------------------------------------------------------


def test_default_chunk_rows_shrink_with_the_width_of_the_run():
    from rnecli import defaults
    from rnecli.chunking import chunk_rows, row_bytes

    arm = load_robot(ROOT / "sample_data" / "arm7.urdf")
    talos = load_robot(DATA / "talos_reduced.urdf")
    floating = talos.with_floating_base()
    # The 7-joint arm keeps the old fixed default: nothing changes for it.
    assert chunk_rows(arm) == defaults.CHUNK_SAMPLES == 65536
    widths = [chunk_rows(arm), chunk_rows(talos), chunk_rows(floating), chunk_rows(floating, loads=2),
              chunk_rows(floating, wrenches=True)]
    assert widths == sorted(widths, reverse=True) and widths[0] > widths[1] and widths[2] > widths[4]
    assert row_bytes(floating) > row_bytes(talos) > row_bytes(arm)
    # The measured bound (bench/floating_base.py): a floating humanoid's chunk fits the byte budget.
    assert chunk_rows(floating) * row_bytes(floating) <= defaults.CHUNK_BYTES
    assert chunk_rows(floating) <= 16384
    for rows in widths:
        assert rows % defaults.CHUNK_MIN_SAMPLES == 0 and rows >= defaults.CHUNK_MIN_SAMPLES
    assert chunk_rows(floating, budget=1) == defaults.CHUNK_MIN_SAMPLES  # never below the minimum


def test_the_run_reads_with_the_scaled_chunk_length_unless_one_is_given(tmp_path, monkeypatch):
    import rnecli.run as run_module
    from rnecli.chunking import chunk_rows
    from rnecli.pipeline import TorqueOptions

    model = load_robot(DATA / "talos_reduced.urdf").with_floating_base()
    seen = []
    real = run_module.read_trajectory_chunks

    def spy(path, **options):
        seen.append(options.get("chunk_rows"))
        return real(path, **options)
    monkeypatch.setattr(run_module, "read_trajectory_chunks", spy)
    log = tmp_path / "walk.csv"
    write_standing_csv(log, model, 40)
    for read_options in (None, {"chunk_rows": None}, {"chunk_rows": 7}):
        run_module.run_torques(DATA / "talos_reduced.urdf", log, tmp_path / "o.csv", TorqueOptions(), model=model,
                               read_options=read_options)
    assert seen == [chunk_rows(model), chunk_rows(model), 7]


def write_standing_csv(path, model, T, *, loads=()):
    """A small floating-base log: joints, base pose (a slow turn through a quaternion sign flip), loads."""
    t = np.arange(T) / 100.0
    names = model.independent_names
    k = np.arange(1, len(names) + 1)
    columns = {"time": t}
    q = 0.3 * np.sin(np.outer(t, 0.5 + 0.1 * k) + k)
    for j, name in enumerate(names):
        columns[f"position/{name}"] = q[:, j]
    angle = 0.5 * np.sin(2 * t)
    quat = np.column_stack([0.1 * np.sin(angle / 2), np.zeros(T), np.sin(angle / 2) * 0.99, np.cos(angle / 2)])
    quat /= np.linalg.norm(quat, axis=1, keepdims=True)
    quat[T // 2:] *= -1  # the same rotations, the other sign
    pos = np.column_stack([0.3 * t, 0.05 * np.sin(3 * t), 0.9 + 0.02 * np.cos(3 * t)])
    for axis, column in zip("xyz", pos.T):
        columns[f"base/position/{axis}"] = column
    for axis, column in zip("xyzw", quat.T):
        columns[f"base/orientation/{axis}"] = column
    for j, link in enumerate(loads):
        for c, name in enumerate([f"force/{a}" for a in "xyz"] + [f"moment/{a}" for a in "xyz"]):
            columns[f"wrench/{link}/{name}"] = np.sin((j + 1) * t + c) * (40.0 if c < 3 else 2.0)
    data = np.column_stack(list(columns.values()))
    path.write_text(",".join(columns) + "\n" + "\n".join(",".join(repr(float(x)) for x in row) for row in data) + "\n")
    return columns
