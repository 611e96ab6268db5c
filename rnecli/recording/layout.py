"""The recording's default layout (a Rerun blueprint, sent with the first chunk): the robot and the
summary on the left; on the right, tabs of one effort plot per joint (computed, measured, friction
and limits together) and one plot per quantity with every joint.
"""

from __future__ import annotations

from typing import Sequence


def blueprint(joint_entities: Sequence[str], *, measured: bool, friction: bool):
    """The default layout for the independent joints' entity path parts ``joint_entities``;
    ``measured``: the input had measured efforts (and so residuals); ``friction``: friction is on."""
    import rerun.blueprint as rrb

    quantities = ["effort", "position", "velocity", "acceleration"]
    if measured:
        quantities[1:1] = ["measured_effort", "residual"]
    if friction:
        quantities.append("friction")
    per_joint = []
    for joint in joint_entities:
        contents = [f"/effort/{joint}", f"/effort_limit/{joint}/**"]
        if measured:
            contents.append(f"/measured_effort/{joint}")
        if friction:
            contents.append(f"/friction/{joint}")
        per_joint.append(rrb.TimeSeriesView(origin="/", contents=contents, name=joint))
    tabs: list = [rrb.Grid(*per_joint, name="effort by joint")]
    tabs += [rrb.TimeSeriesView(origin=f"/{q}", name=q.replace("_", " ")) for q in quantities]
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(rrb.Spatial3DView(origin="/", name="robot"),
                         rrb.TextDocumentView(origin="/summary", name="summary"), row_shares=[3, 1]),
            rrb.Tabs(*tabs),
            column_shares=[2, 3]),
        collapse_panels=False)
