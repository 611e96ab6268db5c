"""The recording's default layout (a Rerun blueprint): the robot and the summary on the left; on the
right, tabs of one effort plot per joint (computed, measured, friction and, when the data come near
them, the limits), one plot per quantity with every joint, and every joint's effort as a % of its
limit.

What makes the per-joint plots readable (issue 16):

* the y-range follows the data (:func:`effort_range`): a ±87 N·m limit no longer flattens a 6.8 N·m
  torque; the limits are drawn only when the peak reaches :data:`LIMIT_SHOWN_FROM` of them (else the
  "% of limit" tab shows how far they are);
* headroom above the data for the legend (top right), so it does not cover the curves;
* one colour and width per role, set as overrides in these views only (the all-joints tabs keep
  Rerun's colour per joint): computed thick dark blue, measured orange, friction purple, limits grey.
"""

from __future__ import annotations

from typing import Sequence

#: Draw a joint's ±effort limit in its plot only when its peak |τ| reaches this fraction of it.
LIMIT_SHOWN_FROM = 0.4
#: Room above the data for the legend, as a fraction of the data's span.
LEGEND_HEADROOM = 0.35
#: (RGB, line width) per role in the per-joint effort plots.
ROLE_STYLE = {"effort": ((31, 78, 156), 2.5), "measured_effort": ((224, 123, 0), 1.5),
              "friction": ((123, 63, 160), 1.0), "effort_limit": ((110, 110, 110), 1.0)}


def limit_shown(peak: float, limit: float) -> bool:
    """Whether a joint's plot draws its ±limit: it has one and the data come near it."""
    return limit == limit and limit != float("inf") and limit > 0 and peak >= LIMIT_SHOWN_FROM * limit


def effort_range(low: float, high: float, limit: float | None) -> tuple[float, float]:
    """The y-range of a joint's effort plot: the data's [low, high] (and ±limit when drawn), with
    5 % below and :data:`LEGEND_HEADROOM` above for the legend."""
    if limit is not None:
        low, high = min(low, -limit), max(high, limit)
    span = high - low
    if not span > 0:
        span = max(abs(high), 1.0)
    return low - 0.05 * span, high + LEGEND_HEADROOM * span


def blueprint(joint_entities: Sequence[str], *, measured: bool, friction: bool,
              ranges: Sequence[tuple[float, float] | None] | None = None,
              limits: Sequence[bool] | None = None, percent: bool = False):
    """The default layout for the independent joints' entity path parts ``joint_entities``;
    ``measured``: the input had measured efforts (and so residuals); ``friction``: friction is on.
    ``ranges``: per joint the effort plot's y-range (None: Rerun's own); ``limits``: per joint,
    whether its plot draws the ±limit (default: all); ``percent``: add the "% of limit" tab."""
    import rerun as rr
    import rerun.blueprint as rrb

    def style(role):
        colour, width = ROLE_STYLE[role]
        return rr.SeriesLines(colors=[colour], widths=[width])

    quantities = ["effort", "position", "velocity", "acceleration"]
    if measured:
        quantities[1:1] = ["measured_effort", "residual"]
    if friction:
        quantities.append("friction")
    per_joint = []
    for k, joint in enumerate(joint_entities):
        contents = [f"/effort/{joint}"]
        overrides: dict = {f"/effort/{joint}": style("effort")}
        if limits is None or limits[k]:
            contents.append(f"/effort_limit/{joint}/**")
            for side in ("upper", "lower"):
                overrides[f"/effort_limit/{joint}/{side}"] = style("effort_limit")
        if measured:
            contents.append(f"/measured_effort/{joint}")
            overrides[f"/measured_effort/{joint}"] = style("measured_effort")
        if friction:
            contents.append(f"/friction/{joint}")
            overrides[f"/friction/{joint}"] = style("friction")
        y_range = None if ranges is None else ranges[k]
        per_joint.append(rrb.TimeSeriesView(
            origin="/", contents=contents, name=joint, overrides=overrides,
            axis_y=None if y_range is None else rrb.ScalarAxis(range=y_range),
            plot_legend=rrb.PlotLegend(rrb.Corner2D.RightTop, visible=True)))
    tabs: list = [rrb.Grid(*per_joint, name="effort by joint")]
    tabs += [rrb.TimeSeriesView(origin=f"/{q}", name=q.replace("_", " ")) for q in quantities]
    if percent:
        tabs.append(rrb.TimeSeriesView(origin="/effort_percent", name="effort % of limit"))
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(rrb.Spatial3DView(origin="/", name="robot"),
                         rrb.TextDocumentView(origin="/summary", name="summary"), row_shares=[3, 1]),
            rrb.Tabs(*tabs),
            column_shares=[2, 3]),
        collapse_panels=False)
