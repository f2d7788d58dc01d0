"""One robot's parameters: one table gives the command-line flags, the ROS private params and the docs.

:class:`RobotConfig` *is* the table: each field carries its help text, where it applies (the kinematic
robot process, the ROS robot node, or both) and its check. From it come

* the kinematic robot process's flags (``loop_hz`` -> ``--loop-hz``): :meth:`RobotConfig.add_arguments`,
  :meth:`RobotConfig.from_args`, and back to argv for launchers (:meth:`RobotConfig.to_argv`);
* the robot node's private ROS parameters (``~loop_hz``): :meth:`RobotConfig.from_ros`;
* the parameter tables in docs/api.md (:func:`markdown_table`, which a test compares with the page).

A bad value is an :class:`~multi_robot_task_tree.errors.InputError` naming the flag or the parameter.
The defaults a run shares with the other entry points (loop rate, allocation, traffic, clock, ...) come
from :data:`~multi_robot_task_tree.defaults.RUN`; the protocol's own from ``ControllerParams`` and
``ActivationParams``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import textwrap
import typing
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any

from ..defaults import RUN
from ..errors import InputError
from ..peers.faults import FaultConfig
from ..robot.allocation import MODES as ALLOCATION_MODES
from ..robot.controller import SILENCE_POLICIES, TRAFFIC_MODES, ControllerParams
from ..tree.activation import ActivationParams

PROCESS, ROS = "process", "ros"  # where a parameter applies: the kinematic robot process, the ROS node
BOTH = frozenset({PROCESS, ROS})
REQUIRED = object()
OBJECT_SOURCES = ("ground_truth", "vision")


def _positive(value: float) -> str | None:
    return None if value > 0 and math.isfinite(value) else "must be a finite number > 0"


def _non_negative(value: float) -> str | None:
    return None if value >= 0 and math.isfinite(value) else "must be a finite number >= 0"


def _at_least_one(value: int) -> str | None:
    return None if value >= 1 else "must be at least 1"


def _fraction(value: float) -> str | None:
    return None if 0.0 <= value < 1.0 else "must be in [0, 1)"


def _faults_json(value: str) -> str | None:
    if not value:
        return None
    try:
        FaultConfig.from_dict(json.loads(value), path="faults")
    except json.JSONDecodeError as err:
        return f"not JSON: {err.msg}"
    except InputError as err:
        return str(err)
    return None


def param(default: Any = REQUIRED, help: str = "", *, where: frozenset[str] = BOTH,  # noqa: A002 - argparse's word
          choices: tuple[str, ...] = (), check: Callable[[Any], str | None] | None = None) -> Any:
    """A field of :class:`RobotConfig` with what the flag, the ROS param and the docs need."""
    meta = {"help": help, "where": where, "choices": choices, "check": check, "required": default is REQUIRED}
    if default is REQUIRED:
        return field(default="", metadata=meta)
    return field(default=default, metadata=meta)


@dataclass(frozen=True)
class RobotConfig:
    """Everything one robot is started with. Field order is the order of ``--help`` and the docs."""

    task: str = param(help="task file (YAML)")
    scenario: str = param(help="scenario file (YAML): objects, places, robots, abilities")
    robot: str = param(help="this robot's name, as in the scenario (ROS: default the node's namespace)")
    team_file: str = param("", "team file from make_team_keys: endpoints and public keys")
    key: str = param("", "this robot's secret key file (default: <team file's dir>/<robot>.key_secret)")
    plain: bool = param(False, "plain ZeroMQ links without authentication (logged at start)")
    team: str = param("", "with plain links and no team file: every robot's endpoint, name@host:port,...")
    loop_hz: float = param(RUN.loop_hz, "update-loop rate, cycles per simulated second", check=_positive)
    lease: float = param(ControllerParams.lease_s, "wall seconds of silence after which a teammate is "
                         "presumed gone", check=_positive)
    on_silence: str = param(RUN.on_silence, "a teammate silent for the lease: release its claims and carry on "
                            "(takeover), or keep waiting for it (wait: never a duplicate)", choices=SILENCE_POLICIES)
    traffic: str = param(RUN.traffic, "peer traffic: claims and dones as they happen (changes), or every "
                         "node's state to every peer every cycle as published (paper)", choices=TRAFFIC_MODES)
    allocation: str = param(RUN.allocation, "which free step a robot claims: every robot plans the team's "
                            "remaining work from the shared state and claims its own part (lookahead), or the "
                            "published nearest-first rule (paper)", choices=ALLOCATION_MODES)
    reserve_lead: float = param(ControllerParams.reserve_lead_s, "wall seconds before its step ends at which "
                                "a robot claims its next step, so the claim's round trip is over when it is "
                                "free (kinematic mode, whose steps say when they end); 0: claim only when free",
                                check=_non_negative)
    max_attempts: int = param(ControllerParams.max_attempts, "failed tries of one step after which this "
                              "robot leaves it to its teammates", check=_at_least_one)
    threshold: float = param(ActivationParams.threshold, "activation a leaf needs before it may be taken",
                             check=_non_negative)
    falloff: float = param(ActivationParams.falloff, "share of a node's activation lost every cycle",
                           check=_fraction)
    journal: str = param("", "append every event to this file as a JSON line; read back on restart, so "
                         "what the robot finished stays done")
    faults: str = param("", 'fault injection on this robot\'s sends, as JSON (e.g. {"drop": 0.2})',
                        check=_faults_json)
    # The kinematic robot process only.
    real_time_factor: float = param(RUN.real_time_factor, "simulated seconds per wall second of the kinematic clock",
                                    where=frozenset({PROCESS}), check=_positive)
    world: str = param("", "the run's shared kinematic world, a file (run_experiment makes it); without it "
                       "the robot has a world of its own, which its teammates do not see", where=frozenset({PROCESS}))
    robot_speed: float = param(RUN.robot_speed, "gripper speed, m/s of simulated time, of robots the kinematic motion "
                               "model has no calibration for (the sim's robots move as calibrated)",
                               where=frozenset({PROCESS}), check=_positive)
    t0: float = param(0.0, "the run's common start, UNIX time, at which the kinematic clock reads 0 "
                      "(0: when the process starts)", where=frozenset({PROCESS}), check=_non_negative)
    timeout: float = param(RUN.timeout_s, "give up after this many wall seconds", where=frozenset({PROCESS}),
                           check=_positive)
    out: str = param("", "write this robot's events, executions and statistics here (JSON)",
                     where=frozenset({PROCESS}))
    log_level: str = param(RUN.log_level, "log level", where=frozenset({PROCESS}),
                           choices=("DEBUG", "INFO", "WARNING", "ERROR"))
    # The ROS robot node only.
    run_keys: str = param("", "without a team file: the node that makes this run's keys (ros/run_keys.py), "
                          "whose team file the robot waits for", where=frozenset({ROS}))
    object_source: str = param("ground_truth", "where object poses come from: the sim's /sim/object_poses "
                               "(ground_truth) or the /vision/list_objects service (vision)",
                               where=frozenset({ROS}), choices=OBJECT_SOURCES)
    vision_period: float = param(0.5, "simulated seconds between two looks through the vision service",
                                 where=frozenset({ROS}), check=_positive)
    check_reach: bool = param(True, "leave to teammates what this arm cannot reach (IK at start)",
                              where=frozenset({ROS}))
    min_subscribers: int = param(0, "start work only once this many nodes listen to ~state and ~events "
                                 "(the run monitor, the recorder), so the record has the first steps",
                                 where=frozenset({ROS}), check=lambda v: None if v >= 0 else "must be >= 0")

    # --- the table ------------------------------------------------------------------------------
    @classmethod
    def params(cls, where: str | None = None) -> list[dataclasses.Field]:
        """The table's rows (all, or those that apply to ``where``)."""
        return [f for f in dataclasses.fields(cls) if where is None or where in f.metadata["where"]]

    @staticmethod
    def flag(name: str) -> str:
        return "--" + name.replace("_", "-")

    @staticmethod
    def ros_name(name: str) -> str:
        return "~" + name

    @classmethod
    def from_values(cls, values: Mapping[str, Any], where: str, located: Callable[[str], str],
                    file: str | None = None) -> RobotConfig:
        """Check and convert raw values (missing ones take their defaults); errors name ``located(name)``."""
        types = typing.get_type_hints(cls)
        known = {f.name: f for f in cls.params(where)}
        clean: dict[str, Any] = {}
        for name, raw in values.items():
            if name not in known:
                raise InputError(file, located(name), "unknown parameter" + _did_you_mean(name, known))
            clean[name] = _convert(raw, types[name], located(name), file)
        for name, f in known.items():
            meta = f.metadata
            if meta["required"] and not clean.get(name):
                raise InputError(file, located(name), "required")
            if name not in clean:
                continue
            value = clean[name]
            if meta["choices"] and value not in meta["choices"]:
                raise InputError(file, located(name), f"{value!r} is not one of {', '.join(meta['choices'])}")
            reason = meta["check"](value) if meta["check"] is not None else None
            if reason:
                raise InputError(file, located(name), f"{value!r}: {reason}")
        config = cls(**clean)
        config._check_together(located, file)
        return config

    def _check_together(self, located: Callable[[str], str], file: str | None) -> None:
        if not self.plain and not self.team_file:
            raise InputError(file, located("team_file"), "authenticated links need a team file from "
                             "make_team_keys (or plain links, without authentication)")
        if self.plain and not self.team_file and not self.team:
            raise InputError(file, located("team"), "plain links need the team's endpoints "
                             "(a team list or a team file)")
        try:
            self.controller_params()
        except ValueError as err:
            raise InputError(file, located("lease"), str(err)) from None

    # --- argparse ---------------------------------------------------------------------------------
    @classmethod
    def add_arguments(cls, parser: argparse.ArgumentParser, where: str = PROCESS,
                      skip: Iterable[str] = ()) -> None:
        """One flag per parameter that applies to ``where`` (``skip``: those the caller gives otherwise)."""
        types = typing.get_type_hints(cls)
        skipped = set(skip)
        for f in cls.params(where):
            if f.name in skipped:
                continue
            meta, kind = f.metadata, types[f.name]
            options: dict[str, Any] = {"dest": f.name, "help": _help(f), "default": argparse.SUPPRESS}
            if kind is bool:
                options["action"] = argparse.BooleanOptionalAction
            else:
                options["metavar"] = f.name.upper() if not meta["choices"] else None
                if meta["choices"]:
                    options["choices"] = meta["choices"]
                    del options["metavar"]
            parser.add_argument(cls.flag(f.name), **options)

    @classmethod
    def from_args(cls, args: argparse.Namespace, where: str = PROCESS) -> RobotConfig:
        names = {f.name for f in cls.params(where)}
        values = {name: value for name, value in vars(args).items() if name in names}
        return cls.from_values(values, where, cls.flag)

    def to_argv(self, where: str = PROCESS) -> list[str]:
        """The flags that start a process with this configuration (defaults left out)."""
        argv: list[str] = []
        for f in self.params(where):
            value = getattr(self, f.name)
            if value == f.default:
                continue
            if isinstance(value, bool):
                argv.append(self.flag(f.name) if value else "--no-" + f.name.replace("_", "-"))
            else:
                argv += [self.flag(f.name), repr(value) if isinstance(value, float) else str(value)]
        return argv

    # --- ROS --------------------------------------------------------------------------------------
    @classmethod
    def from_ros(cls, private_params: Mapping[str, Any], namespace_robot: str) -> RobotConfig:
        """From the node's private parameters (name -> value, without the ``~``)."""
        values = dict(private_params)
        values.setdefault("robot", namespace_robot)
        return cls.from_values(values, ROS, cls.ros_name)

    # --- what the parts take ----------------------------------------------------------------------
    def controller_params(self) -> ControllerParams:
        return ControllerParams(
            activation=ActivationParams(threshold=self.threshold, falloff=self.falloff),
            loop_hz=self.loop_hz, lease_s=self.lease, max_attempts=self.max_attempts, traffic=self.traffic,
            on_silence=self.on_silence, allocation=self.allocation, reserve_lead_s=self.reserve_lead)

    def fault_config(self) -> FaultConfig | None:
        return FaultConfig.from_dict(json.loads(self.faults), path=self.flag("faults")) if self.faults else None


def _convert(raw: Any, kind: type, where: str, file: str | None) -> Any:
    """A flag's text or a ROS param's value as ``kind``; ROS gives typed values, argparse strings."""
    if kind is bool:
        if isinstance(raw, bool):
            return raw
        if isinstance(raw, str) and raw.lower() in ("true", "false"):
            return raw.lower() == "true"
        raise InputError(file, where, f"expected true or false, got {raw!r}")
    if kind is str:
        if isinstance(raw, str):
            return raw
        raise InputError(file, where, f"expected a string, got {raw!r}")
    if isinstance(raw, bool):
        raise InputError(file, where, f"expected a number, got {raw!r}")
    try:
        value = kind(raw) if not isinstance(raw, str) else kind(raw.strip())
    except (TypeError, ValueError):
        what = "an integer" if kind is int else "a number"
        raise InputError(file, where, f"expected {what}, got {raw!r}") from None
    if kind is int and isinstance(raw, float) and raw != value:
        raise InputError(file, where, f"expected an integer, got {raw!r}")
    return value


def _did_you_mean(name: str, known: Iterable[str]) -> str:
    import difflib

    close = difflib.get_close_matches(name, list(known), n=1)
    return f" (did you mean {close[0]}?)" if close else ""


def _help(f: dataclasses.Field) -> str:
    meta = f.metadata
    if meta["required"]:
        return f"{meta['help']} (required)"
    if f.default in ("", False):
        return meta["help"]
    return f"{meta['help']} (default {f.default})"


def text_table(where: str) -> str:
    """The parameters for ``where`` as plain text, for a program's ``--help``."""
    types = typing.get_type_hints(RobotConfig)
    name_of = RobotConfig.flag if where == PROCESS else RobotConfig.ros_name
    rows = []
    for f in RobotConfig.params(where):
        meta = f.metadata
        kind = "|".join(meta["choices"]) if meta["choices"] else types[f.name].__name__
        default = "required" if meta["required"] else f"default {f.default!r}" if f.default != "" else ""
        rows.append((name_of(f.name), kind, default, meta["help"]))
    lines = []
    for name, kind, default, text in rows:
        lines.append(f"    {name} ({kind}{', ' + default if default else ''})")
        lines += textwrap.wrap(text, width=100, initial_indent=" " * 8, subsequent_indent=" " * 8)
    return "\n".join(lines)


def markdown_table(where: str) -> str:
    """The parameters for ``where`` as a Markdown table (docs/api.md holds both)."""
    types = typing.get_type_hints(RobotConfig)
    name_of = RobotConfig.flag if where == PROCESS else RobotConfig.ros_name
    lines = ["| parameter | type | default | meaning |", "| --- | --- | --- | --- |"]
    for f in RobotConfig.params(where):
        meta = f.metadata
        kind = " \\| ".join(meta["choices"]) if meta["choices"] else types[f.name].__name__
        default = "required" if meta["required"] else f"`{f.default}`" if f.default != "" else '`""`'
        lines.append(f"| `{name_of(f.name)}` | {kind} | {default} | {meta['help']} |")
    return "\n".join(lines)
