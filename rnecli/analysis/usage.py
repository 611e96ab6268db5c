"""``--verbose``: what a run used of its input, said once, at the first chunk: the columns (CSV) or
topics (MCAP) read, the model joints they matched, the joints held by ``--default-position``, and
what was ignored (columns that are no quantity of a joint, joints the model does not have).

The CSV header is read again here (one line; cheap) so that the ignored columns can be named; the
reader itself never parses them.
"""

from __future__ import annotations

from pathlib import Path

from .. import console


def csv_columns(path, model_joints, *, require_time: bool = True) -> list[str]:
    """Lines describing a CSV file's header against the model's joints (``model_joints``)."""
    from ..io.csv import QUANTITIES, read_header

    header = read_header(path)
    wanted = set(model_joints)
    used, other_joints, ignored = [], set(), []
    for name in header:
        if name == "time":
            used.append(name) if require_time else ignored.append(name)
            continue
        quantity, sep, joint = name.partition("/")
        if not sep:
            quantity, joint = "position", name
        if quantity not in QUANTITIES or not joint or "/" in joint:
            ignored.append(name)
        elif joint in wanted:
            used.append(name)
        else:
            other_joints.add(joint)
            ignored.append(name)
    lines = [f"columns used ({len(used)}): {', '.join(used) or 'none'}"]
    if ignored:
        lines.append(f"columns ignored ({len(ignored)}): {', '.join(ignored)}")
    if other_joints:
        lines.append(f"joints in the file that the model does not have (ignored): {', '.join(sorted(other_joints))}")
    return lines


class InputUsage:
    """Run observer: at the first chunk, :func:`rnecli.console.detail` lines on what was used."""

    def __init__(self, model, trajectory, *, default_position=(), topics=()):
        self.model = model
        self.trajectory = trajectory
        self.held = tuple(default_position)
        self.topics = tuple(topics)
        self._done = False

    def lines(self, chunk) -> list[str]:
        names = self.model.independent_names
        path = Path(str(self.trajectory))
        out = []
        if path.suffix.lower() == ".csv" and path.is_file():
            out += csv_columns(path, [n for n in names if n not in self.held])
        topics = chunk.trajectory.metadata.get("topics") if hasattr(chunk, "trajectory") else None
        if topics:
            out.append(f"topics read: {topics}")
        file_joints = chunk.trajectory.metadata.get("file_joints") if hasattr(chunk, "trajectory") else None
        matched = [n for n in names if n not in self.held]
        out.append(f"model joints matched ({len(matched)}): {', '.join(matched) or 'none'}")
        if self.held:
            out.append(f"joints held by --default-position: {', '.join(self.held)}")
        if file_joints and not path.suffix.lower() == ".csv":
            extra = [j for j in file_joints if j not in names]
            if extra:
                out.append(f"joints in the input that the model does not have (ignored): {', '.join(extra)}")
        return out

    def on_chunk(self, chunk) -> None:
        if not self._done:
            self._done = True
            for line in self.lines(chunk):
                console.detail(line)

    def finish(self, summary) -> None:
        pass
