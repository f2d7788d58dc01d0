"""A robot's journal: its events, one JSON line each, appended as they happen.

The controller emits DONE before the 'done' message leaves, and the journal is line-buffered, so what
a teammate may know was done is in the file even if the process is killed the moment after. A
restarted robot reads its DONE events back (:meth:`Journal.done_labels`) and keeps those steps done;
``run_experiment`` reads every robot's journal to build the run's executions
(:func:`~multi_robot_task_tree.analysis.executions.executions_from_events`).
"""

from __future__ import annotations

import json

from ..errors import InputError
from ..robot.events import Event, EventKind


class Journal:
    """Appends each event to ``path`` as a JSON line."""

    def __init__(self, path: str):
        self.path = path
        try:
            self.file = open(path, "a", buffering=1)  # noqa: SIM115 - line-buffered, closed by close()
        except OSError as err:
            raise InputError(path, "", f"cannot open the journal for writing: {err.strerror}") from None

    def write(self, event: Event) -> None:
        self.file.write(json.dumps(event.to_dict()) + "\n")

    def close(self) -> None:
        self.file.close()

    @staticmethod
    def read(path: str) -> list[Event]:
        """The journal's events in file order; [] when there is no journal yet.

        A last line cut short (the process was killed while writing it) is left out; any other bad
        line is an :class:`InputError` naming the line, since a robot must not guess what it did.
        """
        try:
            with open(path) as f:
                lines = f.read().splitlines()
        except FileNotFoundError:
            return []
        except OSError as err:
            raise InputError(path, "", f"cannot read the journal: {err.strerror}") from None
        events = []
        for number, line in enumerate(lines, start=1):
            try:
                data = json.loads(line)
            except json.JSONDecodeError as err:
                if number == len(lines):
                    break  # cut short by a kill
                raise InputError(path, f"line {number}", f"not JSON: {err.msg}") from None
            events.append(Event.from_dict(data, path=f"line {number}", file=path))
        return events

    @staticmethod
    def done_labels(path: str, robot: str) -> set[str]:
        """Labels of the leaves ``robot`` finished according to the journal at ``path``."""
        return {e.label for e in Journal.read(path) if e.robot == robot and e.kind is EventKind.DONE}
