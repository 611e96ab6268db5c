"""Issue 16 item 7: the Rerun layout shows the curves — read back from the recording's blueprint."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest
from click.testing import CliRunner

pytest.importorskip("rerun")

import rerun.blueprint as rrb  # noqa: E402

from rnecli.cli import main  # noqa: E402
from rnecli.loaders import load_robot  # noqa: E402
from rnecli.recording.layout import LIMIT_SHOWN_FROM  # noqa: E402

SAMPLES = Path(__file__).resolve().parent.parent / "sample_data"


def read_store(path, blueprint: bool):
    """{entity path: {column: values}} of the recording's (or its blueprint's) store."""
    from rerun.chunk import RrdReader

    reader = RrdReader(str(path))
    store = reader.blueprints()[0] if blueprint else reader.recordings()[0]
    out: dict[str, dict] = {}
    for chunk in reader.stream(store=store).to_chunks():
        batch = chunk.to_record_batch()
        entry = out.setdefault(chunk.entity_path, {})
        for name in batch.schema.names:
            if not name.startswith("rerun.controls"):
                column = batch.column(name)
                if pa.types.is_timestamp(column.type) or pa.types.is_duration(column.type):
                    column = column.cast(pa.int64())  # ns as integers: to_pylist would need pandas for them
                entry.setdefault(name, []).extend(column.to_pylist())
    return out


def views(store):
    """{view name: {"contents": [...], "range": (lo, hi) | None, "legend": corner, "overrides": {entity: colour}}}."""
    out = {}
    for path, entry in store.items():
        if path.startswith("/view/") and path.count("/") == 2 and "ViewBlueprint:display_name" in entry:
            view = {"contents": [], "range": None, "legend": None, "overrides": {}, "widths": {}}
            contents = store.get(path + "/ViewContents", {}).get("ViewContents:query")
            if contents:
                view["contents"] = contents[-1]
            axis = store.get(path + "/ScalarAxis", {}).get("ScalarAxis:range")
            if axis:
                view["range"] = tuple(axis[-1][0])
            legend = store.get(path + "/PlotLegend", {}).get("PlotLegend:corner")
            if legend:
                view["legend"] = legend[-1][0]
            prefix = path + "/ViewContents/overrides"
            for other, values in store.items():
                if other.startswith(prefix) and "SeriesLines:colors" in values:
                    entity = other[len(prefix):].rsplit("/visualizers/", 1)[0]
                    view["overrides"][entity] = values["SeriesLines:colors"][-1][0]
                    view["widths"][entity] = values["SeriesLines:widths"][-1][0]
            out[entry["ViewBlueprint:display_name"][-1][0]] = view
    return out


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    folder = tmp_path_factory.mktemp("layout")
    out, rrd = folder / "t.csv", folder / "t.rrd"
    result = CliRunner().invoke(main, ["torques", str(SAMPLES / "arm7.urdf"), str(SAMPLES / "arm7_trajectory_full.csv"),
                                       "-o", str(out), "--rerun", str(rrd), "-q"], catch_exceptions=False)
    assert result.exit_code == 0, result.output
    return out, rrd


def test_the_y_range_follows_the_data_and_limits_show_only_when_near(recording):
    out, rrd = recording
    model = load_robot(SAMPLES / "arm7.urdf")
    csv = np.genfromtxt(out, delimiter=",", names=True)
    measured = np.genfromtxt(SAMPLES / "arm7_trajectory_full.csv", delimiter=",", names=True)
    found = views(read_store(rrd, blueprint=True))
    store = read_store(rrd, blueprint=False)
    limits = model.effort_limit[model.independent]
    shown = 0
    for k, joint in enumerate(model.independent_names):
        view = found[joint]
        tau = csv["effort" + joint]
        peak = np.abs(tau).max()
        near = peak >= LIMIT_SHOWN_FROM * limits[k]
        assert (f"/effort_limit/{joint}/**" in view["contents"]) == near
        low, high = view["range"]
        friction = np.array([v[0] for v in store[f"/friction/{joint}"]["Scalars:scalars"] if v], float)
        data = np.concatenate([tau, measured["effort" + joint], friction])  # what the plot draws
        assert low <= data.min() and high >= data.max()  # the data fit
        if near:
            shown += 1
            assert low <= -limits[k] and high >= limits[k]
        else:  # the range is the data's, not the limit's
            assert high - low < 2.0 * (data.max() - data.min()) and high < limits[k]
        assert high - data.max() >= 0.3 * (data.max() - data.min())  # room at the top for the legend
        assert view["legend"] == rrb.Corner2D.RightTop.value  # top right, in the headroom
    assert 0 < shown < model.dof  # this sample has both kinds


def test_series_styles_are_distinct_per_role(recording):
    _, rrd = recording
    view = views(read_store(rrd, blueprint=True))["arm7_joint2"]
    colours = {entity.split("/")[1]: colour for entity, colour in view["overrides"].items()}
    assert set(colours) >= {"effort", "measured_effort", "friction", "effort_limit"}
    assert len({colours[r] for r in ("effort", "measured_effort", "friction", "effort_limit")}) == 4

    def rgb(packed):
        return np.array([(packed >> 24) & 255, (packed >> 16) & 255, (packed >> 8) & 255], float)
    # Friction and limit are far apart in colour; computed is the thickest line.
    assert np.linalg.norm(rgb(colours["friction"]) - rgb(colours["effort_limit"])) > 60
    widths = {entity.split("/")[1]: w for entity, w in view["widths"].items()}
    assert widths["effort"] > widths["measured_effort"] > widths["friction"]


def test_percent_of_limit_series_and_tab(recording):
    out, rrd = recording
    model = load_robot(SAMPLES / "arm7.urdf")
    csv = np.genfromtxt(out, delimiter=",", names=True)
    store = read_store(rrd, blueprint=False)
    assert "effort % of limit" in views(read_store(rrd, blueprint=True))
    for k, joint in enumerate(model.independent_names):
        entry = store[f"/effort_percent/{joint}"]
        values = np.array([v[0] for v in entry["Scalars:scalars"] if v], float)
        limit = model.effort_limit[model.independent][k]
        np.testing.assert_allclose(values, 100.0 * csv["effort" + joint] / limit, rtol=1e-15, atol=0)
