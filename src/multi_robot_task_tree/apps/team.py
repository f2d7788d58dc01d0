"""The team launcher: robot processes on one machine, started together, watched, killed on plan.

:func:`launch` starts one OS process per :class:`Member` (a robot, or for a benchmark a group of
robots), kills and restarts them at planned run times (the fault campaign), and waits until every one
has ended or the deadline passed. :func:`kinematic_run` is ``run_experiment``'s kinematic mode on top of
it: one :mod:`~multi_robot_task_tree.apps.kinematic_robot` process per robot of the scenario, each with
its own ZeroMQ endpoint, then one timeline from their journals of events, checked against the tree.
The benchmarks' team (``bench/team.py``) launches its measured robot processes with :func:`launch` too.

Ports are drawn free (``peers.transport.free_ports``), but another program on the machine (a second
test suite, say) may take one before the robot binds it. A robot that finds its port held exits with
``EXIT_ENDPOINT_TAKEN``; the launcher draws it another port, writes it into the run's team file (which
every robot follows: its teammates redial it there) and starts it again, up to :data:`PORT_RETRIES`
times, and says so; when they run out it says that, and the run's violations name the robot.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path

from ..analysis.executions import executions_from_events, run_start_of
from ..analysis.timeline import check_executions, makespan_of
from ..behaviours.kinematic_world import KinematicWorld, check_reach_covers, sim_reach
from ..defaults import RUN
from ..peers.team import TEAM_FILE, move_member, write_team
from ..peers.transport import Endpoint, free_ports
from ..robot.clocks import ScaledClock
from ..robot.events import Event, EventKind
from ..scenario import Scenario, check_task_against_scenario, load_scenario
from ..tree.loader import load_task
from ..tree.nodes import TaskTree
from .journal import Journal
from .kinematic_robot import EXIT_ENDPOINT_TAKEN
from .params import PROCESS, RobotConfig

log = logging.getLogger("multi_robot_task_tree.team")

STARTUP_S = 1.0
"""Wall time the robot processes get to import and bind before the run's clock starts."""
EXTRA_WAIT_S = 10.0
"""After a run's timeout, how long processes get to write their reports before they are killed."""
RAM_DIR = Path("/dev/shm")
PORT_RETRIES = 3
"""New ports a robot is given, one after another, when another process holds the one it was given."""


def run_dir_base() -> str | None:
    """Where a kinematic run's directory goes (None: the temp directory, ``TMPDIR`` or ``/tmp``).

    The directory holds the world every robot writes at each start of a step (``world.json``, under
    its lock), the robots' journals and the run's keys, and none of it outlives the run. On a RAM file
    system the world's write (lock, read, write, rename) costs half what it does on disk, and it is on
    the path of every decision: 0.24 against 0.57 ms for a 14-object world, 0.42 against 0.91 ms for 28
    objects (median of 300 starts, this machine's ext4 /tmp against /dev/shm, quiet). So /dev/shm when
    it is there and writable, unless ``TMPDIR`` says where temporary files go.
    """
    if os.environ.get("TMPDIR"):
        return None
    return str(RAM_DIR) if RAM_DIR.is_dir() and os.access(RAM_DIR, os.W_OK | os.X_OK) else None


@dataclass
class Member:
    """One process of a team (and its earlier incarnations, if it was restarted)."""

    name: str  # the robot (or, for a benchmark, the group of robots) it runs
    cmd: list[str]
    report: Path
    journal: Path | None = None
    stderr: Path | None = None  # None: the launcher's own stderr
    cwd: str | None = None
    proc: subprocess.Popen | None = None
    killed_at: float | None = None  # run time (simulated seconds) of the SIGKILL
    restart_at: float | None = None
    restarts: int = 0
    abandoned: bool = False  # restarted, but its team had left before it began: stopped, not a final
    # Moves the member to a newly drawn port and tells its teammates (returns the old endpoint and the
    # new one); None: a member the launcher cannot move (its port taken, it just ends).
    move: Callable[[], tuple[Endpoint, Endpoint]] | None = None
    moves: int = 0
    gave_up: str | None = None  # why the launcher stopped starting it: its ports were all taken
    _begins_at_restart: int = 0
    _err: object = field(default=None, repr=False)

    def start(self) -> None:
        if self.stderr is not None and self._err is None:
            self._err = open(self.stderr, "ab")  # noqa: SIM115 - closed in stop
        # Its own process group: a Ctrl-C in the terminal reaches the launcher only, which stops the
        # robots itself (stop) and then removes what it made.
        self.proc = subprocess.Popen(self.cmd, cwd=self.cwd, stderr=self._err or None, start_new_session=True,
                                     stdout=subprocess.DEVNULL if self.stderr is not None else None)

    @property
    def running(self) -> bool:
        return self.proc is not None and self.proc.poll() is None

    def kill(self, clock: ScaledClock) -> None:
        """SIGKILL; ``killed_at`` is read once the process is dead, so it follows all it wrote."""
        if self.running:
            self.proc.send_signal(signal.SIGKILL)
            self.proc.wait()
            self.killed_at = clock.now()

    def begins(self) -> int:
        """How many times the member's journal shows it began (once per incarnation that joined the run)."""
        if self.journal is None:
            return 0
        return sum(1 for event in Journal.read(str(self.journal)) if event.kind is EventKind.BEGIN)

    def starts(self) -> int:
        """How many steps the member's journal shows it has started."""
        return self._count(EventKind.START)

    def dones(self) -> int:
        """How many steps the member's journal shows it has finished."""
        return self._count(EventKind.DONE)

    def _count(self, kind: EventKind) -> int:
        if self.journal is None:
            return 0
        return sum(1 for event in Journal.read(str(self.journal)) if event.kind is kind)

    def stop(self) -> None:
        """SIGTERM (the process writes its report), SIGKILL if it does not end soon after."""
        if self.proc is not None:
            stop_process(self.proc)
        if self._err is not None:
            self._err.close()
            self._err = None

    def read_report(self) -> dict | None:
        return json.loads(self.report.read_text()) if self.report.exists() else None

    def stderr_tail(self, chars: int = 2000) -> str:
        return self.stderr.read_text(errors="replace")[-chars:] if self.stderr and self.stderr.exists() else ""


def stop_process(proc: subprocess.Popen, first: int = signal.SIGTERM, grace_s: float = 5.0) -> None:
    """Signal ``proc``'s process group, then SIGKILL it if it has not ended within ``grace_s``."""
    if proc.poll() is not None:
        return
    try:
        os.killpg(proc.pid, first)
        proc.wait(timeout=grace_s)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
    except ProcessLookupError:
        proc.wait()


class KillAfterDone(threading.Thread):
    """SIGKILLs a member as soon as its journal shows its n-th finished step: the worst moment to die.

    A robot journals DONE before its teammates hear of it, so a kill right after the journal line may
    come before the step's 'done' has left the process. The launcher's loop looks every 20 ms; this
    thread looks at the journals' sizes every half millisecond. With several candidates, the first to
    reach n is killed (``victim``); ``delay_ms``: its journal line to the SIGKILL.
    """

    def __init__(self, candidates: list[Member], n: int, clock: ScaledClock):
        super().__init__(daemon=True)
        self.candidates, self.n, self.clock = candidates, n, clock
        self.stop = threading.Event()
        self.victim: Member | None = None
        self.delay_ms: float | None = None

    def run(self) -> None:
        sizes = {member.name: -1 for member in self.candidates}
        while not self.stop.is_set():
            for member in self.candidates:
                if not member.running:
                    continue  # not started yet, or ended on its own
                try:
                    stat = os.stat(member.journal)
                except OSError:
                    continue
                if stat.st_size != sizes[member.name]:
                    sizes[member.name] = stat.st_size
                    if member.dones() >= self.n:
                        self.delay_ms = round(1000 * (time.time() - stat.st_mtime), 2)
                        member.kill(self.clock)
                        self.victim = member
                        return
            time.sleep(0.0005)


def launch(members: list[Member], clock: ScaledClock, deadline_s: float, *,
           kill: Mapping[str, float] | None = None, kill_at_start: Mapping[str, int] | None = None,
           kill_after_done: Mapping[str, int] | None = None,
           restart: Mapping[str, float] | None = None) -> dict[str, float]:
    """Start every member, carry out the kill and restart plans, return when all have ended.

    ``kill``: member -> run time (simulated seconds from the run's start, the team's earliest BEGIN in
    the members' journals) at which its process gets SIGKILL;
    ``kill_at_start``: member -> n, SIGKILL as soon as its journal shows it started its n-th step (an
    event, not a time: the same moment of the run however loaded the machine); ``kill_after_done``:
    member -> n, SIGKILL within about a millisecond of the journal line of its n-th finished step
    (:class:`KillAfterDone`; member ``"*"``: whichever member gets there first); ``restart``: member -> seconds after its kill at which a new process takes
    its place (same endpoint, new incarnation). ``deadline_s``: wall seconds from now after which whatever
    still runs is stopped. The processes never outlive the call, also when it is interrupted. Returns,
    per member killed after a step, the milliseconds from its journal line to the SIGKILL.
    """
    team = _Launch(members, clock, kill, kill_at_start, kill_after_done, restart)
    deadline = time.monotonic() + deadline_s
    try:
        team.start()
        while time.monotonic() < deadline and team.step():
            time.sleep(0.02)
    finally:  # past the time budget, or interrupted: SIGTERM lets a robot write its report
        team.stop()
    return team.kill_delays()


class _Launch:
    """One launch under way: its members, what is still due to be killed or restarted, and when."""

    def __init__(self, members: list[Member], clock: ScaledClock, kill: Mapping[str, float] | None,
                 kill_at_start: Mapping[str, int] | None, kill_after_done: Mapping[str, int] | None,
                 restart: Mapping[str, float] | None):
        self.members, self.clock = members, clock
        self.by_name = {member.name: member for member in members}
        self.kill_plan, self.kill_on_start = dict(kill or {}), dict(kill_at_start or {})
        self.restart = dict(restart or {})
        self.run_start: float | None = None
        self.watchers = [KillAfterDone(members if name == "*" else [self.by_name[name]], n, clock)
                         for name, n in (kill_after_done or {}).items()]

    def start(self) -> None:
        for member in self.members:
            member.start()
        for watcher in self.watchers:
            watcher.start()

    def step(self) -> bool:
        """One look at the team: the kills and restarts that are due, a member whose port was taken
        started again on another. False once nothing is left to do (no kill or restart pending, no
        member running)."""
        now = self.clock.now()
        self._kill_due(now)
        self._restart_watched_victims()
        for member in self.members:
            self._move_if_port_taken(member)
            self._restart_or_abandon(member, now)
        pending = self.kill_plan or self.kill_on_start or any(m.restart_at is not None for m in self.members)
        return bool(pending) or any(m.running for m in self.members)

    def _kill_due(self, now: float) -> None:
        if self.kill_plan and self.run_start is None:
            self.run_start = run_start_in(self.members)
        due = [name for name, at in self.kill_plan.items() if self.run_start is not None and now - self.run_start >= at]
        due += [name for name, n in self.kill_on_start.items() if self.by_name[name].starts() >= n]
        for name in due:
            member = self.by_name[name]
            member.kill(self.clock)
            self.kill_plan.pop(name, None)
            self.kill_on_start.pop(name, None)
            # A robot that had already finished and left is not brought back: alone, with
            # nobody left to tell it what was done, it would do the whole task again.
            if name in self.restart and member.killed_at is not None:
                member.restart_at = member.killed_at + self.restart[name]

    def _restart_watched_victims(self) -> None:
        """A member killed after a step is restarted like any other kill."""
        for watcher in self.watchers:
            victim = watcher.victim
            if (victim is not None and victim.killed_at is not None and victim.name in self.restart
                    and not victim.restarts and victim.restart_at is None):
                victim.restart_at = victim.killed_at + self.restart[victim.name]

    def _move_if_port_taken(self, member: Member) -> None:
        """A member that exited because another process holds its port: on a new port, again."""
        if (member.move is None or member.proc is None or member.gave_up is not None
                or member.proc.poll() != EXIT_ENDPOINT_TAKEN):
            return
        if member.moves >= PORT_RETRIES:
            member.gave_up = (f"robot {member.name} never ran: every port it was given was held by another "
                              f"process ({PORT_RETRIES + 1} tries)")
            log.error("team: %s", member.gave_up)
            return
        member.moves += 1
        old, new = member.move()
        log.warning("team: robot %s could not listen on %s:%d (another process holds the port); starting it "
                    "again on %s:%d, its teammates told (new port %d of %d)", member.name, old.host, old.port,
                    new.host, new.port, member.moves, PORT_RETRIES)
        member.start()

    def _others_running(self, member: Member) -> bool:
        return any(other.running for other in self.members if other is not member)

    def _restart_or_abandon(self, member: Member, now: float) -> None:
        if member.restart_at is not None and now >= member.restart_at:
            member.restart_at = None
            if not self._others_running(member):
                return  # the rest of the team has finished and left: nobody to rejoin
            member.restarts += 1
            member._begins_at_restart = member.begins()
            member.start()
        elif (member.restarts and member.running and not member.abandoned
              and member.begins() == member._begins_at_restart and not self._others_running(member)):
            # Restarted, still forming its team, and the team has finished and left meanwhile:
            # alone, with nobody to tell it what was done, it would do the whole task again.
            member.abandoned = True
            member.stop()

    def stop(self) -> None:
        for watcher in self.watchers:
            watcher.stop.set()
            if watcher.is_alive():
                watcher.join()
        for member in self.members:
            member.stop()

    def kill_delays(self) -> dict[str, float]:
        return {w.victim.name: w.delay_ms for w in self.watchers if w.victim is not None}


def run_start_in(members: list[Member]) -> float | None:
    """The earliest BEGIN in the members' journals (None while no robot has begun)."""
    begins = [e.time for m in members if m.journal is not None for e in Journal.read(str(m.journal))
              if e.kind is EventKind.BEGIN]
    return min(begins, default=None)


def journal_events(member: Member) -> list[Event]:
    """A robot's events from its journal, and its kill: a behaviour under way then was interrupted."""
    events = Journal.read(str(member.journal)) if member.journal is not None else []
    if member.killed_at is not None:
        events.append(Event(member.killed_at, member.name, EventKind.END, reason="killed"))
    return events


def kinematic_run(task: str, scenario_file: str, *, timeout: float = RUN.timeout_s,
                  real_time_factor: float = RUN.real_time_factor, robot_speed: float = RUN.robot_speed,
                  loop_hz: float = RUN.loop_hz, traffic: str = RUN.traffic, host: str = RUN.host,
                  log_level: str = RUN.log_level, extra_args: dict | None = None,
                  faults: dict | None = None, kill: dict[str, float] | None = None,
                  kill_at_start: dict[str, int] | None = None, restart: dict[str, float] | None = None,
                  plain: bool = False, allocation: str = RUN.allocation, kill_after_done: dict[str, int] | None = None,
                  companions: Callable[[Path | None, list[Endpoint], float], list[subprocess.Popen]] | None = None,
                  ports: Callable[[int, str], list[int]] = free_ports) -> dict:
    """Run the team once, kinematically, and return the run's JSON document (see README).

    ``faults``: fault injection for every robot's sends (peers/faults.py fields). ``kill``,
    ``kill_at_start``, ``kill_after_done`` and ``restart``: as :func:`launch`, by robot. ``extra_args``:
    robot -> {flag: value} added to its command line. Links are CURVE-authenticated with keys made for
    this run, unless ``plain``. ``companions(team_file, endpoints, t0)`` starts processes beside the
    robots (the fault campaign's attackers; ``team_file`` is None with plain links); they are killed
    when the run ends. ``ports(n, host)``: where the robots' ports come from (n free ports on host), at
    the start and for a robot whose port another process took before it bound it (see the module).
    """
    tree = load_task(task)
    scenario = load_scenario(scenario_file)
    check_task_against_scenario(tree, scenario)
    names = [robot.name for robot in scenario.robots]
    check_plan_names(scenario, kill, kill_at_start, kill_after_done, restart)
    team = [Endpoint(name, host, port) for name, port in zip(names, ports(len(names), host), strict=True)]
    reach = sim_reach(scenario)  # the sim's IK for the robots it has: about a second, before the clock starts
    check_reach_covers(tree, scenario, reach)
    clock = ScaledClock(time.time() + STARTUP_S, real_time_factor)
    with tempfile.TemporaryDirectory(prefix="mrtt_run_", dir=run_dir_base()) as tmp:
        # The team's one world, in which their behaviours move the objects (behaviours/kinematic_world.py).
        world = Path(tmp, "world.json")
        KinematicWorld.create(world, scenario, t0=clock.t0, real_time_factor=real_time_factor,
                              robot_speed=robot_speed, reach=reach)
        team_file, links = team_links(Path(tmp), team, plain)
        base = RobotConfig(task=task, scenario=scenario_file, robot=names[0], **links, loop_hz=loop_hz,
                           traffic=traffic, allocation=allocation, faults=json.dumps(faults) if faults else "",
                           real_time_factor=real_time_factor, robot_speed=robot_speed, t0=clock.t0,
                           world=str(world), timeout=timeout, log_level=log_level)
        members = [robot_member(base, name, Path(tmp), (extra_args or {}).get(name, {}),
                                port_mover(team_file, name, host, ports)) for name in names]
        extra = companions(None if plain else team_file, team, clock.t0) if companions else []
        try:
            kill_delays = launch(members, clock, STARTUP_S + timeout + EXTRA_WAIT_S, kill=kill,
                                 kill_at_start=kill_at_start, kill_after_done=kill_after_done, restart=restart)
        finally:
            end_companions(extra)
        reports = {m.name: m.read_report() for m in members}
        events = [e for m in members for e in journal_events(m)]
    return run_document(tree, scenario, members, reports, events, kill_delays)


def check_plan_names(scenario: Scenario, kill, kill_at_start, kill_after_done, restart) -> None:
    """An unknown robot in a kill or restart plan is an InputError (``"*"``: any robot, after a step)."""
    for name in (*(kill or {}), *(kill_at_start or {}), *(set(kill_after_done or {}) - {"*"}), *(restart or {})):
        scenario.robot(name)


def team_links(run_dir: Path, team: list[Endpoint], plain: bool) -> tuple[Path, dict[str, object]]:
    """How the robots learn their team: a team file with keys made for the run under ``run_dir``, which
    every robot follows (so a robot moved to another port is found there), and its path. With plain
    links the keys are there but unused."""
    team_file = Path(run_dir, "keys", TEAM_FILE)
    write_team(team_file.parent, team)
    return team_file, {"plain": True, "team_file": str(team_file)} if plain else {"team_file": str(team_file)}


def port_mover(team_file: Path, robot: str, host: str,
               ports: Callable[[int, str], list[int]]) -> Callable[[], tuple[Endpoint, Endpoint]]:
    """A member's ``move``: a newly drawn port for ``robot``, written into the team file its teammates
    follow; returns the endpoint it had and the new one."""

    def move() -> tuple[Endpoint, Endpoint]:
        new = Endpoint(robot, host, ports(1, host)[0])
        return move_member(team_file, new), new

    return move


def end_companions(procs: list[subprocess.Popen]) -> None:
    for proc in procs:
        if proc.poll() is None:
            proc.kill()
        proc.wait()


def robot_member(base: RobotConfig, name: str, run_dir: Path, extra_args: Mapping[str, object],
                 move: Callable[[], tuple[Endpoint, Endpoint]] | None = None) -> Member:
    """Robot ``name`` of a kinematic run as a team member: ``base`` for it, its journal and report in
    ``run_dir``, ``extra_args`` ({flag: value}) added to its command line; ``move``: see Member."""
    journal, report = Path(run_dir, f"{name}.journal"), Path(run_dir, f"{name}.json")
    config = dataclasses.replace(base, robot=name, journal=str(journal), out=str(report))
    cmd = [sys.executable, "-m", "multi_robot_task_tree.apps.kinematic_robot", *config.to_argv(PROCESS)]
    for flag, value in extra_args.items():
        cmd += [flag, str(value)]
    return Member(name, cmd, report, journal, move=move)


def run_document(tree: TaskTree, scenario: Scenario, members: list[Member], reports: dict[str, dict | None],
                 events: list[Event], kill_delays: dict[str, float]) -> dict:
    """The run's JSON: the executions on one timeline from the journals, checked against the tree;
    kills, restarts and what each robot reported."""
    run_start = run_start_of(events)  # time 0 of the tables: the team's earliest BEGIN
    records = executions_from_events(events, run_start)
    # The run is complete when the robots alive at the end all saw the task done.
    finals = {m.name: reports[m.name] for m in members
              if (m.killed_at is None or m.restarts) and not m.abandoned}
    completed = bool(finals) and all(rep is not None and rep["completed"] for rep in finals.values())
    violations = check_executions(tree, records, completed=completed)
    violations += [m.gave_up for m in members if m.gave_up is not None]
    lost = [m.name for m in members if m.name in finals and reports[m.name] is None and m.gave_up is None]
    if lost:
        violations.append(f"no report from robot(s) {', '.join(lost)} (crashed)")
    return {
        "task": tree.name,
        "scenario": scenario.name,
        "robots": [robot.name for robot in scenario.robots],
        "executions": [e.to_dict() for e in records],
        "makespan": round(makespan_of(records), 3),
        "completed": completed,
        "violations": violations,
        "killed": {m.name: round(m.killed_at - run_start, 3) for m in members if m.killed_at is not None},
        "restarted": sorted(m.name for m in members if m.restarts),
        "abandoned": sorted(m.name for m in members if m.abandoned),
        "kill_delays_ms": kill_delays,
        "robot_stats": {name: rep and {k: rep.get(k) for k in ("stats", "transport", "cycles", "loop_period_ms")}
                        for name, rep in reports.items()},
        # What each robot of the run's end knew was done (an abandoned restart never rejoined: left out).
        "robot_done": {m.name: reports[m.name]["done"] for m in members
                       if reports[m.name] is not None and not m.abandoned},
    }
