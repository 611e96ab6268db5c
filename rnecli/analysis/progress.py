"""Progress on standard error for long runs: a click progress bar advanced by every chunk, and a
cheap estimate of a CSV file's sample count to size it."""

from __future__ import annotations

from pathlib import Path


def estimate_rows(path) -> int | None:
    """Rough number of data rows of a CSV file, from its size and the length of its first lines."""
    path = Path(str(path))
    if path.suffix.lower() != ".csv" or not path.is_file():
        return None
    size = path.stat().st_size
    with open(path, "rb") as handle:
        head = handle.read(1 << 16)
    lines = head.split(b"\n")
    header = len(lines[0]) + 1
    body = lines[1:-1] if len(lines) > 2 else lines[1:]
    if not body:
        return None
    per_row = sum(len(line) + 1 for line in body) / len(body)
    return max(1, int(round((size - header) / per_row)))


class ProgressObserver:
    """A progress bar on standard error (click's), advanced by the samples of every chunk."""

    def __init__(self, total_samples: int, *, label: str = "rnecli torques", file=None):
        import sys

        import click

        self._bar = click.progressbar(length=int(total_samples), label=label, file=file or sys.stderr,
                                      show_pos=False, show_percent=True, show_eta=True)
        self._bar.__enter__()
        self._done = 0
        self._total = int(total_samples)
        self._closed = False

    def on_chunk(self, chunk) -> None:
        n = chunk.trajectory.n_samples
        step = max(0, min(n, self._total - self._done))  # the total is an estimate: never overshoot
        self._done += step
        if step:
            self._bar.update(step)

    def finish(self, summary=None) -> None:
        """The run is complete: fill the bar (the total was an estimate) and close it."""
        if not self._closed and self._total > self._done:
            self._bar.update(self._total - self._done)
            self._done = self._total
        self.close()

    def close(self) -> None:
        """Close the bar where it stands (also after a failed run)."""
        if not self._closed:
            self._closed = True
            self._bar.__exit__(None, None, None)
