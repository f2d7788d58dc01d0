"""The tuning of one robot's loop and protocol: :class:`ControllerParams`.

Every part of the controller reads the one instance it was built with, so a value is set in one place
and every part sees it alike. What a run chooses (the loop rate, the traffic mode, the silence policy,
the allocation rule) defaults to the run defaults' table (:data:`~multi_robot_task_tree.defaults.RUN`),
as every entry point's does; the protocol's own timings are set here.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from ..defaults import RUN
from ..tree.activation import ActivationParams
from . import allocation

TRAFFIC_MODES = ("changes", "paper")
SILENCE_POLICIES = ("takeover", "wait")


@dataclass
class ControllerParams:
    """Tuning of one robot's loop and protocol.

    ``loop_hz`` is in cycles per simulated second (the team clock); every ``*_s`` is wall seconds.
    """

    activation: ActivationParams = field(default_factory=ActivationParams)
    loop_hz: float = RUN.loop_hz  # cycles per simulated second (the published implementation's rate)
    heartbeat_s: float = 0.25  # how often a robot says it is alive
    # A teammate silent this long is presumed gone and its claims are released. Well above the longest
    # pause a healthy process has on a loaded 2-core machine (safety rests on it: docs/claims.md).
    lease_s: float = 2.0
    claim_timeout_s: float = 0.5  # a claim not granted by then is given up and retried
    claim_resend_s: float = 0.1  # unanswered teammates get the claim again this often (lost messages)
    digest_s: float = 1.0  # how often a robot sends the summary that repairs lost messages
    max_attempts: int = 3  # failed tries of one leaf after which this robot leaves it to others
    # A step the world says may not start now (its object is held, say) is not claimed again before this.
    world_retry_s: float = 0.5
    # A teammate's 'done' the world does not show yet is checked again for this long before it is refused
    # (the world's view may lag the teammate's by a pose message).
    done_grace_s: float = 1.0
    traffic: str = RUN.traffic  # "changes": send on change; "paper": every node to every peer every cycle
    # What a silent teammate's claims become after the lease (docs/claims.md, "Assumptions"):
    # "takeover": released, the team carries on (a cut-off robot that still works may be duplicated);
    # "wait": kept, and its grant still awaited (never a duplicate; a dead robot stalls its part).
    on_silence: str = RUN.on_silence
    # Which free step a robot claims (robot/allocation.py): "paper", the published nearest-first rule;
    # "lookahead" (the default), every robot plans the team's remaining work and claims its own part.
    # The look-ahead needs a model of the team (where each robot starts, how long steps take), which the
    # Controller does not have: it is given the allocator built from it (apps/assembly.make_allocator),
    # and refuses to start without one. Only "paper" it can build itself.
    allocation: str = RUN.allocation
    # A robot whose running step ends within this many wall seconds (when the executor can say when:
    # ``ends_at``) claims the step it will take next, as it would choose once free; 0: never. So the
    # claim's round trip to every teammate overlaps the end of the work instead of following it.
    reserve_lead_s: float = 0.15

    def __post_init__(self) -> None:
        if self.loop_hz <= 0:
            raise ValueError(f"loop_hz must be > 0, got {self.loop_hz}")
        if self.lease_s <= self.heartbeat_s:
            raise ValueError(f"lease_s ({self.lease_s}) must exceed heartbeat_s ({self.heartbeat_s})")
        if self.max_attempts < 1:
            raise ValueError(f"max_attempts must be >= 1, got {self.max_attempts}")
        if self.traffic not in TRAFFIC_MODES:
            raise ValueError(f"traffic must be one of {TRAFFIC_MODES}, got {self.traffic!r}")
        if self.on_silence not in SILENCE_POLICIES:
            raise ValueError(f"on_silence must be one of {SILENCE_POLICIES}, got {self.on_silence!r}")
        if self.allocation not in allocation.MODES:
            raise ValueError(f"allocation must be one of {allocation.MODES}, got {self.allocation!r}")
        if not self.reserve_lead_s >= 0.0:
            raise ValueError(f"reserve_lead_s must be >= 0, got {self.reserve_lead_s}")

    @property
    def period(self) -> float:
        """One loop period of team time, in simulated seconds."""
        return 1.0 / self.loop_hz

    def allocator_for(self, given: allocation.Allocator | None) -> allocation.Allocator:
        """The allocator a controller runs: the one ``given``, which must be the rule :attr:`allocation`
        names; without one, the paper's rule if that is the one named. A look-ahead is built from the
        team's model (every robot's start, the steps' durations), which the controller does not have."""
        if given is None:
            if self.allocation != allocation.NearestFirst.mode:
                raise ValueError(f"allocation {self.allocation!r} needs its allocator, built from the team's "
                                 f"model, which the controller does not have: pass allocator=allocation.LookAhead"
                                 f"(...) (apps/assembly.make_allocator builds it), or ask for ControllerParams("
                                 f"allocation={allocation.NearestFirst.mode!r})")
            given = allocation.NearestFirst()
        if given.mode != self.allocation:
            raise ValueError(f"allocation {self.allocation!r} asked for, but the allocator given is "
                             f"{given.mode!r} (a look-ahead is built from the team's model: "
                             f"allocation.LookAhead)")
        return given
