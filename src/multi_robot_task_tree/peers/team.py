"""The team file and the robots' key files: who is on the team, where it listens, which key is its own.

``make_team_keys --out DIR pr2@10.0.0.5:5601 baxter@10.0.0.6:5602`` writes

* ``DIR/team.yaml`` — public: every robot's name, host, port and CURVE public key. Copy it to every
  robot.
* ``DIR/<robot>.key_secret`` — private: that robot's key pair, mode 0600, in ZeroMQ's certificate
  format. Copy it to that robot only. ``DIR/<robot>.key`` holds its public key alone.

At start a robot loads the team file and its own secret key file (:func:`curve_for`). A secret key file
that group or others can read is refused, saying so: a leaked key lets anyone speak as that robot.
Keys never appear in messages or logs.

While it runs, a robot follows its team file's endpoints (:class:`TeamFileWatch`): a teammate given
another host or port there (:func:`move_member`: the team launcher moving a robot whose port another
process took) is redialled there. Keys and the team's members are read at start only.
"""

from __future__ import annotations

import datetime
import logging
import os
import re
import stat
import time
from dataclasses import dataclass
from pathlib import Path

import yaml
import zmq

from ..errors import InputError
from ..validation import read_yaml
from .curve import CurveConfig, check_key
from .transport import Endpoint

log = logging.getLogger("multi_robot_task_tree.peers")

TEAM_FILE = "team.yaml"
SECRET_SUFFIX = ".key_secret"
PUBLIC_SUFFIX = ".key"
_KEY_LINE = re.compile(r'^\s*(public|secret)-key\s*=\s*"(.{40})"\s*$')


@dataclass(frozen=True)
class TeamMember:
    endpoint: Endpoint
    public_key: bytes

    @property
    def robot(self) -> str:
        return self.endpoint.robot


@dataclass(frozen=True)
class Team:
    """The robots of a team as the team file lists them."""

    members: tuple[TeamMember, ...]
    file: str | None = None

    @property
    def robots(self) -> list[str]:
        return [member.robot for member in self.members]

    def member(self, robot: str) -> TeamMember:
        for member in self.members:
            if member.robot == robot:
                return member
        raise InputError(self.file, "robots", f"robot {robot!r} is not on the team ({', '.join(self.robots)})")

    def endpoints(self) -> list[Endpoint]:
        """Every robot's endpoint, in the team file's order."""
        return [member.endpoint for member in self.members]

    def peers_of(self, robot: str) -> list[Endpoint]:
        """Everybody's endpoint but ``robot``'s own: what a robot's transport connects to."""
        self.member(robot)
        return [member.endpoint for member in self.members if member.robot != robot]

    @property
    def public_keys(self) -> dict[str, bytes]:
        return {member.robot: member.public_key for member in self.members}


def load_team(path: str | os.PathLike[str]) -> Team:
    """Read and check a team file; InputError names the file, the robot and the field at fault."""
    file = str(path)
    return parse_team(read_yaml(file), file)


def parse_team(data: object, file: str | None = None) -> Team:
    if not isinstance(data, dict) or set(data) != {"robots"}:
        raise InputError(file, "", "a team file is a mapping with one key, 'robots'")
    robots = data["robots"]
    if not isinstance(robots, dict) or not robots:
        raise InputError(file, "robots", "must map each robot name to {host, port, public_key}")
    members = []
    seen_endpoints: dict[tuple[str, int], str] = {}
    seen_keys: dict[bytes, str] = {}
    for robot, entry in robots.items():
        where = f"robots.{robot}"
        if not isinstance(entry, dict):
            raise InputError(file, where, "must be a mapping {host, port, public_key}")
        missing = sorted({"host", "port", "public_key"} - set(entry))
        extra = sorted(set(map(str, entry)) - {"host", "port", "public_key"})
        if missing:
            raise InputError(file, where, f"missing {', '.join(missing)}")
        if extra:
            raise InputError(file, f"{where}.{extra[0]}", "unknown field (known: host, port, public_key)")
        try:
            endpoint = Endpoint(str(robot), entry["host"], entry["port"])
        except InputError as err:
            raise InputError(file, where, err.reason) from None
        try:
            key = check_key(entry["public_key"] if isinstance(entry["public_key"], str) else "", "")
        except InputError as err:
            raise InputError(file, f"{where}.public_key", err.reason) from None
        address = (endpoint.host, endpoint.port)
        if address in seen_endpoints:
            raise InputError(file, where, f"listens on {endpoint.host}:{endpoint.port} like {seen_endpoints[address]}")
        if key in seen_keys:
            raise InputError(file, f"{where}.public_key", f"the same key as {seen_keys[key]}'s")
        seen_endpoints[address] = endpoint.robot
        seen_keys[key] = endpoint.robot
        members.append(TeamMember(endpoint, key))
    return Team(tuple(members), file)


def load_key_pair(path: str | os.PathLike[str]) -> tuple[bytes, bytes]:
    """``(public, secret)`` from a secret key file; refuses one that group or others may read."""
    file = str(path)
    try:
        info = os.stat(file)
    except FileNotFoundError:
        raise InputError(file, "", "no such key file") from None
    except OSError as err:
        raise InputError(file, "", f"cannot read the key file: {err.strerror or err}") from None
    if not stat.S_ISREG(info.st_mode):
        raise InputError(file, "", "is not a regular file")
    loose = stat.S_IMODE(info.st_mode) & 0o077
    if loose:
        who = " and ".join(name for name, bits in (("group", 0o070), ("others", 0o007)) if loose & bits)
        raise InputError(file, "", f"the secret key file is open to {who} (mode "
                         f"{stat.S_IMODE(info.st_mode):04o}); refusing to use a key others may have read. "
                         f"Run: chmod 600 {file}")
    try:
        text = Path(file).read_text(encoding="ascii")
    except (OSError, UnicodeDecodeError) as err:
        raise InputError(file, "", f"cannot read the key file: {getattr(err, 'strerror', None) or err}") from None
    keys: dict[str, bytes] = {}
    for line in text.splitlines():
        match = _KEY_LINE.match(line)
        if match:
            keys[match.group(1)] = match.group(2).encode("ascii")
    if "secret" not in keys or "public" not in keys:
        raise InputError(file, "", "not a secret key file: needs public-key and secret-key lines "
                         "(as make_team_keys writes them)")
    try:
        public, secret = check_key(keys["public"], ""), check_key(keys["secret"], "")
    except InputError as err:
        raise InputError(file, "", err.reason) from None
    if zmq.curve_public(secret) != public:
        raise InputError(file, "", "the secret key does not belong to the public key in the same file")
    return public, secret


def curve_for(team: Team, robot: str, secret_key_file: str | os.PathLike[str] | None = None) -> CurveConfig:
    """The CURVE settings for ``robot``: its key pair (default ``<team dir>/<robot>.key_secret``)."""
    member = team.member(robot)
    if secret_key_file is None:
        base = Path(team.file).parent if team.file else Path(".")
        secret_key_file = base / f"{robot}{SECRET_SUFFIX}"
    public, secret = load_key_pair(secret_key_file)
    if public != member.public_key:
        raise InputError(str(secret_key_file), "", f"this key pair is not the one {team.file or 'the team file'} "
                         f"lists for {robot}")
    return CurveConfig(secret_key=secret, public_key=public, team_public_keys=team.public_keys)


# -- writing ------------------------------------------------------------------------------------------


def _certificate(public: bytes, secret: bytes | None) -> str:
    """ZeroMQ's certificate text (``zmq.auth.load_certificate`` reads it too)."""
    kind = "Secret" if secret is not None else "Public"
    lines = [
        f"#   ****  Generated on {datetime.datetime.now():%Y-%m-%d %H:%M:%S} by make_team_keys  ****",
        f"#   ZeroMQ CURVE **{kind}** Certificate",
        "#   DO NOT PROVIDE THIS FILE TO OTHER USERS nor change its permissions." if secret else
        "#   Exchange securely, or use a secure mechanism to verify the contents of this file.",
        "",
        "metadata",
        "curve",
        f'    public-key = "{public.decode("ascii")}"',
    ]
    if secret is not None:
        lines.append(f'    secret-key = "{secret.decode("ascii")}"')
    return "\n".join(lines) + "\n"


def _write_private(path: Path, text: str, force: bool) -> None:
    """Create ``path`` with mode 0600 from the first byte on (never briefly readable by others)."""
    flags = os.O_WRONLY | os.O_CREAT | os.O_TRUNC | (0 if force else os.O_EXCL)
    if force and path.exists():
        path.unlink()  # a new file gets 0600 even if the old one was looser
    try:
        descriptor = os.open(path, flags, 0o600)
    except FileExistsError:
        raise InputError(str(path), "", "exists already; pass --force to replace the team's keys") from None
    with os.fdopen(descriptor, "w", encoding="ascii") as out:
        out.write(text)
    os.chmod(path, 0o600)  # whatever the umask


def write_team(out_dir: str | os.PathLike[str], endpoints: list[Endpoint], force: bool = False) -> list[Path]:
    """Make a key pair per robot and the team file under ``out_dir``; returns the files written."""
    if not endpoints:
        raise InputError(None, "robots", "name at least one robot@host:port")
    names = [endpoint.robot for endpoint in endpoints]
    twice = sorted({name for name in names if names.count(name) > 1})
    if twice:
        raise InputError(None, "robots", f"robot {twice[0]} is given twice")
    addresses = [(endpoint.host, endpoint.port) for endpoint in endpoints]
    if len(set(addresses)) != len(addresses):
        raise InputError(None, "robots", "two robots are given the same host:port")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    team_file = out / TEAM_FILE
    if not force:  # check everything first, so a refusal leaves no half-written team behind
        for path in [team_file, *(out / f"{e.robot}{suffix}" for e in endpoints
                                   for suffix in (SECRET_SUFFIX, PUBLIC_SUFFIX))]:
            if path.exists():
                raise InputError(str(path), "", "exists already; pass --force to replace the team's keys")
    written: list[Path] = []
    team: dict[str, dict[str, object]] = {}
    for endpoint in endpoints:
        public, secret = zmq.curve_keypair()
        secret_file = out / f"{endpoint.robot}{SECRET_SUFFIX}"
        public_file = out / f"{endpoint.robot}{PUBLIC_SUFFIX}"
        _write_private(secret_file, _certificate(public, secret), force)
        _write_private(public_file, _certificate(public, None), force)
        written += [secret_file, public_file]
        team[endpoint.robot] = {"host": endpoint.host, "port": endpoint.port, "public_key": public.decode("ascii")}
    header = (
        "# Team file written by make_team_keys: every robot, where it listens, its CURVE public key.\n"
        "# Public: copy it to every robot. Each <robot>.key_secret goes to that robot only (mode 0600).\n"
    )
    body = yaml.safe_dump({"robots": team}, sort_keys=False, default_flow_style=False, width=200)
    tmp = team_file.with_suffix(".yaml.tmp")
    tmp.write_text(header + body, encoding="ascii")
    tmp.replace(team_file)
    written.append(team_file)
    parse_team(yaml.safe_load(team_file.read_text()), str(team_file))  # what we wrote reads back
    return written


def move_member(team_file: str | os.PathLike[str], endpoint: Endpoint) -> Endpoint:
    """Give ``endpoint.robot`` the host and port of ``endpoint`` in the team file (its key unchanged),
    replacing the file at once, as a whole (its readers never see half of it); returns the old endpoint."""
    path = Path(team_file)
    team = load_team(path)
    old = team.member(endpoint.robot).endpoint
    data = read_yaml(str(path))
    key = next(k for k in data["robots"] if str(k) == endpoint.robot)  # YAML may have read "7" as 7
    data["robots"][key].update(host=endpoint.host, port=endpoint.port)
    parse_team(data, str(path))  # still a team: e.g. no two robots on one host:port
    lines = [line for line in path.read_text(encoding="ascii").splitlines(keepends=True) if line.startswith("#")]
    body = yaml.safe_dump(data, sort_keys=False, default_flow_style=False, width=200)
    tmp = path.with_suffix(".yaml.tmp")
    tmp.write_text("".join(lines) + body, encoding="ascii")
    tmp.replace(path)
    return old


WATCH_S = 0.1
"""How often at most a robot looks at its team file's stamp (one ``stat``)."""


class TeamFileWatch:
    """A team file followed while the robot runs: ``moved()`` returns the teammates whose endpoint in
    it is not the one last known (the transport redials them), each change once.

    It looks at the file's stamp (size, modification time, inode) at most every ``every_s`` seconds and
    reads it again only when that changed; the first look reads it, so a change made between the
    robot's start and its first look is not missed. A file that does not read (an operator's typo) is
    warned about once per change and changes nothing; robots added to it are ignored (the team is the
    one the robot started with).
    """

    def __init__(self, path: str | os.PathLike[str], robot: str, known: list[Endpoint],
                 every_s: float = WATCH_S, clock=time.monotonic):
        self.path, self.robot, self.every_s, self._clock = str(path), robot, every_s, clock
        self._known = {endpoint.robot: endpoint for endpoint in known if endpoint.robot != robot}
        self._stamp: tuple[int, int, int] | None = None
        self._next = 0.0

    def moved(self) -> list[Endpoint]:
        now = self._clock()
        if now < self._next:
            return []
        self._next = now + self.every_s
        try:
            info = os.stat(self.path)
        except OSError:
            return []  # replaced right now, or gone: the robot keeps what it knows
        stamp = (info.st_size, info.st_mtime_ns, info.st_ino)
        if stamp == self._stamp:
            return []
        self._stamp = stamp
        try:
            endpoints = load_team(self.path).endpoints()
        except InputError as err:
            log.warning("robot %s: the team file changed and does not read (%s); keeping the endpoints known",
                        self.robot, err)
            return []
        out = [e for e in endpoints if e.robot in self._known and self._known[e.robot] != e]
        self._known.update((e.robot, e) for e in out)
        return out
