"""The answer of a check: whether it holds and, when it does not, why.

Checks are asked of the world before a step starts (``behaviours/``: may it start, is its effect
there) and of an arm before a goal is taken (``sim/reach.py``: can it grasp there). Their answers go
into events, logs and error messages, so a bare ``False`` is not enough: a :class:`Check` carries the
reason with it, and is truthy exactly when it holds.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Check:
    ok: bool
    reason: str = ""

    def __bool__(self) -> bool:
        return self.ok


HOLDS = Check(True)
