"""``runs.jsonl``: the runs of a comparison as they finish, one JSON object a line.

Each finished run is appended at once, as one ``write`` of a whole line, then flushed to disk
(``fsync``), so a comparison killed at any moment loses at most the runs still in flight. A
crash in the middle of a write leaves a last line without its newline: reading detects it as
cut off, never parses it as a result, and :meth:`RunLog.resume` cuts it away so that the file
stays valid JSONL and the run is done again.

Every line carries its run's options fingerprint (:meth:`~drake_ibvs.batch.specs.RunSpec.
fingerprint`): resuming with other options is an error that names the option, not a silent mix
of two comparisons.
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
from collections.abc import Iterable, Iterator, Sequence
from pathlib import Path
from typing import Any

from drake_ibvs.batch.specs import RunSpec, row_key
from drake_ibvs.errors import DrakeIbvsError

__all__ = ["RUNS_FILE", "RunLog", "check_options"]

RUNS_FILE = "runs.jsonl"
#: How each fingerprint entry is given on the command line (for the mismatch message).
_OPTION_NAMES = {
    "features": "--features",
    "renderer": "--renderer",
    "duration": "--duration",
    "noise_px": "--noise",
    "scenario": "the task's scenario",
}


@contextlib.contextmanager
def _interrupts_deferred() -> Iterator[None]:
    """Hold SIGINT back while a line is written: Ctrl-C lands between lines, not inside one."""
    if not hasattr(signal, "pthread_sigmask"):
        yield
        return
    previous = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, previous)


class RunLog:
    """The ``runs.jsonl`` of a comparison (module docstring).

    Args:
        path: the file (created by the first :meth:`append`).
    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self._fd: int | None = None

    def read(self) -> tuple[list[dict[str, Any]], int | None]:
        """The recorded rows, and the byte offset of a cut-off last line (None: none).

        Raises:
            DrakeIbvsError: a complete line that is not a run (the file was edited or is not
                a ``runs.jsonl``).
        """
        try:
            data = self.path.read_bytes()
        except FileNotFoundError:
            return [], None
        except OSError as error:
            raise DrakeIbvsError(f"cannot read {self.path}: {error}") from error
        end = data.rfind(b"\n") + 1  # the complete lines end here
        rows = []
        for number, line in enumerate(data[:end].splitlines(), start=1):
            try:
                row = json.loads(line)
                row_key(row)
            except (ValueError, TypeError, KeyError):
                raise DrakeIbvsError(
                    f"line {number} of {self.path} is not a run of drake-ibvs compare; remove "
                    "it (or the file) to go on."
                ) from None
            rows.append(row)
        return rows, (end if end < len(data) else None)

    def resume(self, specs: Sequence[RunSpec]) -> tuple[list[dict[str, Any]], bool]:
        """Read the file back for ``--resume``: the rows recorded, and whether a cut-off last
        line was dropped (the file is cut back to its last whole line; that run is redone).

        Raises:
            DrakeIbvsError: a line that is not a run, or a recorded run of ``specs`` made with
                other options (:func:`check_options`).
        """
        rows, cut_at = self.read()
        check_options(rows, specs, self.path)
        if cut_at is not None:
            try:
                os.truncate(self.path, cut_at)
            except OSError as error:
                raise DrakeIbvsError(f"cannot repair {self.path}: {error}") from error
        return rows, cut_at is not None

    def append(self, row: dict[str, Any]) -> None:
        """Append one run as one line, and flush it to disk."""
        line = (json.dumps(row) + "\n").encode()
        with _interrupts_deferred():
            try:
                if self._fd is None:
                    flags = os.O_WRONLY | os.O_APPEND | os.O_CREAT
                    self._fd = os.open(self.path, flags, 0o644)
                written = os.write(self._fd, line)
                while written < len(line):  # a short write (a full disk): finish or fail
                    written += os.write(self._fd, line[written:])
                os.fsync(self._fd)
            except OSError as error:
                raise DrakeIbvsError(
                    f"cannot write {self.path}: {error}; the runs recorded so far are kept, "
                    "--resume goes on from them."
                ) from error

    def rewrite(self, rows: Iterable[dict[str, Any]]) -> None:
        """Replace the file by ``rows``, atomically (a crash leaves the old file or the new)."""
        self.close()
        temporary = self.path.with_name(self.path.name + ".tmp")
        with _interrupts_deferred():
            with open(temporary, "w") as file:
                for row in rows:
                    file.write(json.dumps(row) + "\n")
                file.flush()
                os.fsync(file.fileno())
            os.replace(temporary, self.path)

    def close(self) -> None:
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None


def check_options(
    rows: Iterable[dict[str, Any]], specs: Sequence[RunSpec], path: str | Path = RUNS_FILE
) -> None:
    """Refuse recorded runs of ``specs`` whose options differ from the specs'.

    Raises:
        DrakeIbvsError: naming the first option that differs, with both values.
    """
    wanted = {spec.key: spec for spec in specs}
    for row in rows:
        spec = wanted.get(row_key(row))
        if spec is None:
            continue
        recorded = row.get("options")
        if not isinstance(recorded, dict):
            raise DrakeIbvsError(
                f"{path} has runs without their options (another version of drake-ibvs wrote "
                "it); use another --output-dir."
            )
        for name, value in spec.fingerprint().items():
            if recorded.get(name) != value:
                option = _OPTION_NAMES.get(name, name)
                raise DrakeIbvsError(
                    f"{path} was run with other options: {option} was {recorded.get(name)!r} "
                    f"({spec.label()}), now {value!r}. Resume with the same options, or use "
                    "another --output-dir."
                )
