"""Set-up installs what the project runs: every command and every imported library comes from a Debian
package that tools/setup.sh installs or pulls in, or from the project's venv.

On a machine where something was installed by hand, the project may work only by that accident (it did:
`rosrun` came from a manual install, and a fresh machine failed). So the commands are read from the code
itself: the program of every subprocess call in Python, the commands of the shell scripts and the
Makefile, the nodes of the launch files, and the commands README, docs and --help texts tell users to
run; the libraries from every import. Each one is then traced to the Debian package that owns its file
(dpkg -S), and that package must be in what set-up's list pulls in (apt-cache depends --recurse, without
recommends, as set-up installs), or be part of every Debian system (priority required).
"""

from __future__ import annotations

import ast
import importlib.util
import os
import re
import shutil
import subprocess
import sys
from functools import cache
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE_LIST = ROOT / "tools" / "debian-packages.txt"
VENV = Path(sys.prefix).resolve()
OUR_PACKAGE = "multi_robot_task_tree"
# Given on the machine README's two commands start from: the clone they run in was made with git.
GIVEN = {"git"}

pytestmark = [
    pytest.mark.slow,  # a dpkg query per command and library
    pytest.mark.skipif(Path("/opt/ros/noetic/setup.bash").exists() or shutil.which("dpkg") is None,
                       reason="set-up takes ROS from /opt/ros/noetic here, not from Debian's packages"),
]


# --- what set-up installs ---------------------------------------------------------------------------

def setup_packages() -> list[str]:
    """The names in tools/debian-packages.txt, as tools/setup.sh reads them."""
    return [name for line in PACKAGE_LIST.read_text().splitlines() for name in line.split("#")[0].split()]


@cache
def provided_packages() -> frozenset[str]:
    """Set-up's packages, everything they depend on (not recommends), and the required base system."""
    names = setup_packages()
    out = subprocess.run(["apt-cache", "depends", "--recurse", "--installed", "--no-recommends", "--no-suggests",
                          "--no-conflicts", "--no-breaks", "--no-replaces", "--no-enhances", *names],
                         capture_output=True, text=True, check=True).stdout
    closure = {line.strip().split(":")[0] for line in out.splitlines() if line and not line[0].isspace()}
    base = subprocess.run(["dpkg-query", "-W", "-f", "${Package} ${Priority} ${Essential}\n"],
                          capture_output=True, text=True, check=True).stdout
    required = {fields[0] for fields in map(str.split, base.splitlines())
                if len(fields) >= 2 and (fields[1] == "required" or fields[-1] == "yes")}
    return frozenset(closure | required)


def owner(path: str) -> str | None:
    """The Debian package that owns ``path`` (trying the merged-/usr spellings too), or None."""
    real = os.path.realpath(path)
    candidates = [path, real]
    for p in (path, real):
        for a, b in (("/usr/bin/", "/bin/"), ("/usr/sbin/", "/sbin/"), ("/usr/lib/", "/lib/")):
            if p.startswith(a):
                candidates.append(b + p[len(a):])
            elif p.startswith(b):
                candidates.append(a + p[len(b):])
    for candidate in dict.fromkeys(candidates):
        result = subprocess.run(["dpkg", "-S", candidate], capture_output=True, text=True)
        if result.returncode == 0:
            return result.stdout.split(":")[0].split(",")[0].strip()
    return None


def check_provided(kind: str, name: str, path: str | None, where: str) -> str | None:
    """Why ``name`` (found at ``path``) is not provided by set-up, or None when it is."""
    if path is None:
        return f"{kind} {name} ({where}) is not installed here at all"
    if Path(path).resolve().is_relative_to(VENV) or Path(path).is_relative_to(VENV):
        return None  # the project's venv: requirements.txt
    package = owner(path)
    if package is None:
        return f"{kind} {name} ({where}) is {path}, which no Debian package installed (a manual install?)"
    if package not in provided_packages():
        return (f"{kind} {name} ({where}) comes from the Debian package {package}, which set-up neither installs "
                f"nor pulls in: add it to tools/debian-packages.txt")
    return None


# --- what the project runs ----------------------------------------------------------------------------

EXECUTABLES = [p for p in [*(ROOT / "scripts").iterdir(), *(ROOT / "bench").iterdir()] if p.is_file() and not p.suffix]
PY_SOURCES = sorted({*ROOT.glob("src/**/*.py"), *ROOT.glob("test/**/*.py"), *ROOT.glob("bench/**/*.py"),
                     *(p for p in EXECUTABLES if "python" in p.read_text(errors="replace").partition("\n")[0])})
SHELL_SOURCES = sorted({*ROOT.glob("tools/*.sh"), ROOT / "rosenv", ROOT / ".ci" / "run",
                        *(p for p in EXECUTABLES if "sh" in p.read_text(errors="replace").partition("\n")[0]
                          and p not in PY_SOURCES)})
SUBPROCESS_CALLS = {"run", "Popen", "check_output", "check_call", "call"}
COMMAND_NAME = re.compile(r"[A-Za-z][\w.+-]*")


def _first_strings(node: ast.AST, assigned: dict[str, list[ast.AST]], depth: int = 0) -> set[str]:
    """The constant program names a command list may start with, following the names assigned to it."""
    if depth > 3:
        return set()
    if isinstance(node, ast.Name):
        return {s for value in assigned.get(node.id, []) for s in _first_strings(value, assigned, depth + 1)}
    if isinstance(node, (ast.List, ast.Tuple)) and node.elts:
        first = node.elts[0]
        if isinstance(first, ast.Constant) and isinstance(first.value, str):
            return {first.value}
        if isinstance(first, ast.Starred):
            return _first_strings(first.value, assigned, depth + 1)
    return set()


def python_commands(path: Path) -> set[str]:
    """Programs the file runs through subprocess, by name (a path or sys.executable is no command)."""
    tree = ast.parse(path.read_text(), str(path))
    assigned: dict[str, list[ast.AST]] = {}
    for node in ast.walk(tree):
        if isinstance(node, ast.Assign):
            for target in node.targets:
                if isinstance(target, ast.Name):
                    assigned.setdefault(target.id, []).append(node.value)
    forwarders: dict[str, int] = {}  # helper function -> index of the parameter it runs as a command
    commands = set()
    for func in (n for n in ast.walk(tree) if isinstance(n, ast.FunctionDef)):
        params = [a.arg for a in func.args.args]
        vararg = func.args.vararg.arg if func.args.vararg else None
        for call in (n for n in ast.walk(func) if isinstance(n, ast.Call)):
            if _called(call) in SUBPROCESS_CALLS and call.args:
                arg = call.args[0]
                inner = arg.elts[0] if isinstance(arg, (ast.List, ast.Tuple)) and arg.elts else arg
                inner = inner.value if isinstance(inner, ast.Starred) else inner
                if isinstance(inner, ast.Name) and inner.id in (*params, vararg):
                    forwarders[func.name] = params.index(inner.id) if inner.id in params else len(params)
    for call in (n for n in ast.walk(tree) if isinstance(n, ast.Call)):
        name = _called(call)
        if name in SUBPROCESS_CALLS and call.args:
            found = _first_strings(call.args[0], assigned)
        elif name in forwarders and len(call.args) > forwarders[name]:
            arg = call.args[forwarders[name]]
            found = {arg.value} if isinstance(arg, ast.Constant) and isinstance(arg.value, str) else set()
        else:
            continue
        commands |= {command for command in found if COMMAND_NAME.fullmatch(command)}
    return commands


def _called(call: ast.Call) -> str | None:
    func = call.func
    return func.attr if isinstance(func, ast.Attribute) else func.id if isinstance(func, ast.Name) else None


SHELL_WORDS = {
    "if", "then", "else", "elif", "fi", "for", "in", "do", "done", "while", "until", "case", "esac", "function",
    "time", "!", "[", "[[", "]]", "{", "}", "local", "export", "set", "unset", "source", ".", "echo", "printf",
    "cd", "exec", "return", "exit", "read", "shift", "trap", "test", "true", "false", "eval", "declare",
    "mapfile", "wait", "command", "type", "hash", "shopt", "builtin", "let", "pushd", "popd", "umask", "kill",
    "break", "continue", "getopts", "alias", "jobs", "select",
}


def shell_commands(text: str) -> set[str]:
    """First words of the commands in a shell text (best effort; quoted text and comments are skipped)."""
    functions = set(re.findall(r"^\s*([\w-]+)\(\)\s*\{", text, re.M))
    commands = set()
    for line in text.splitlines():
        line = re.sub(r"'[^']*'", "''", line.split(" #")[0] if not line.lstrip().startswith("#") else "")
        line = re.sub(r"\$\(\(.*?\)\)", "0", line)  # arithmetic
        # Double-quoted text is no command, unless it holds a command substitution.
        line = re.sub(r'"(?:[^"\\]|\\.)*"', lambda m: m.group(0) if "$(" in m.group(0) else '""', line)
        for segment in re.split(r"&&|\|\||[|;`({]|\$\(", line):
            for word in segment.split():
                if re.fullmatch(r"[A-Za-z_]\w*=.*", word) or re.fullmatch(r"\$\{?\w+\}?", word):
                    continue  # an assignment or a variable holding a command prefix ($SUDO)
                if word in SHELL_WORDS or word in functions or not COMMAND_NAME.fullmatch(word):
                    break
                commands.add(word)
                break
    return commands


def makefile_commands() -> set[str]:
    recipes = [line.strip().lstrip("@-") for line in (ROOT / "Makefile").read_text().splitlines()
               if line.startswith("\t")]
    # $(...) is make's (variables, functions); the shell's own is written $$(...).
    text = re.sub(r"\$\([^$()]*\)", "x", "\n".join(recipes)).replace("$$", "$")
    return shell_commands(text) | {"make"}


EXAMPLE_LINE = re.compile(r"^\s*(?:\$ )?(\./rosenv |rosrun |roslaunch |make )(.*)$", re.M)


def example_commands(text: str) -> set[str]:
    """Commands a documentation or help text tells users to run: lines starting ./rosenv, rosrun,
    roslaunch or make, and whatever follows && | ; on them."""
    commands = set()
    for match in EXAMPLE_LINE.finditer(text):
        start, rest = match.group(1).strip(), match.group(2).split(" #")[0]
        parts = re.split(r"&&|\|\||[|;]", rest)
        if start == "./rosenv":
            words = parts[0].split()
            if words and COMMAND_NAME.fullmatch(words[0]):
                commands.add(words[0])
        else:
            commands.add(start)
        for part in parts[1:]:
            words = part.split()
            if words and COMMAND_NAME.fullmatch(words[0]) and words[0] not in SHELL_WORDS:
                commands.add(words[0])
    return commands - set(our_scripts())


def python_help_texts(path: Path) -> str:
    tree = ast.parse(path.read_text(), str(path))
    return "\n".join(node.value for node in ast.walk(tree)
                     if isinstance(node, ast.Constant) and isinstance(node.value, str) and "\n" in node.value)


def our_scripts() -> list[str]:
    return sorted(p.name for p in (ROOT / "scripts").iterdir() if p.is_file())


def launch_nodes() -> set[tuple[str, str, str]]:
    """(package, executable, launch file) of every node the launch files start, through after_clock too."""
    nodes = set()
    for launch in ROOT.glob("launch/*.launch"):
        for tag in re.findall(r"<node\b[^>]*>", launch.read_text(), re.S):
            attrs = dict(re.findall(r'(\w+)="([^"]*)"', tag))
            nodes.add((attrs["pkg"], attrs["type"], launch.name))
            if attrs["type"] == "after_clock":
                pkg, exe = attrs["args"].split()[:2]
                nodes.add((pkg, exe, launch.name))
    return nodes


@cache
def all_commands() -> dict[str, list[str]]:
    """Command -> the places that run it (or tell users to)."""
    found: dict[str, list[str]] = {}

    def add(commands: set[str], where: Path) -> None:
        for command in sorted(commands):
            found.setdefault(command, []).append(str(where.relative_to(ROOT)))

    for path in PY_SOURCES:
        add(python_commands(path), path)
        if path.parent.name == "scripts" or "src" in path.parts:
            add(example_commands(python_help_texts(path)), path)
    for path in SHELL_SOURCES:
        add(shell_commands(path.read_text()), path)
    add(makefile_commands(), ROOT / "Makefile")
    for path in [ROOT / "README.md", *ROOT.glob("docs/*.md")]:
        add(example_commands(path.read_text()), path)
    return found


# --- the tests ------------------------------------------------------------------------------------------

def test_the_command_list_is_read_from_the_code():
    commands = all_commands()
    # Commands this project is known to run, each found where it is run: the scan must see them.
    for command, where in {"roslaunch": "experiment.py", "rosrun": "demo.sh", "rostopic": "test_",
                           "rosbag": "test_", "apt-get": "setup.sh", "catkin_make": "", "dot": "watch_tree",
                           "ip": "test_across_machines.py", "rosservice": ""}.items():
        assert command in commands and any(where in place for place in commands[command]), \
            (command, commands.get(command))
    assert len(setup_packages()) > 30 and "rosbash" in setup_packages()


def test_every_command_the_project_runs_comes_from_what_setup_installs():
    path = os.environ["PATH"]
    problems = []
    for command, places in sorted(all_commands().items()):
        if command in GIVEN:
            continue
        problem = check_provided("command", command, shutil.which(command, path=path), ", ".join(places[:3]))
        if problem:
            problems.append(problem)
    assert problems == [], "\n".join(problems)


def test_every_node_the_launch_files_start_is_installed_by_setup():
    import roslib.packages

    problems = []
    for package, executable, launch in sorted(launch_nodes()):
        if package == OUR_PACKAGE:
            if executable not in our_scripts():
                problems.append(f"{launch}: node type {executable} is not in scripts/")
            continue
        found = roslib.packages.find_node(package, executable)
        problem = check_provided("node", f"{package}/{executable}", found[0] if found else None, launch)
        if problem:
            problems.append(problem)
    assert problems == [], "\n".join(problems)


def imported_modules() -> dict[str, str]:
    """Top-level module -> one file importing it (absolute imports; not ours, not the standard library)."""
    local = {p.stem for p in ROOT.glob("test/*.py")} | {"bench", OUR_PACKAGE}
    found: dict[str, str] = {}
    for path in PY_SOURCES:
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                names = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names = [node.module]
            else:
                continue
            for name in names:
                top = name.split(".")[0]
                if top not in sys.stdlib_module_names and top not in local:
                    found.setdefault(top, str(path.relative_to(ROOT)))
    return found


def test_every_library_the_project_imports_comes_from_setup():
    problems = []
    for module, where in sorted(imported_modules().items()):
        spec = importlib.util.find_spec(module)
        origin = None
        if spec is not None:
            origin = spec.origin if spec.origin not in (None, "namespace") else next(iter(spec.submodule_search_locations or []), None)
        problem = check_provided("Python module", module, origin, where)
        if problem:
            problems.append(problem)
    assert problems == [], "\n".join(problems)


def test_the_check_catches_a_command_from_outside_setup(tmp_path):
    # A command owned by a Debian package set-up does not pull in is reported (dpkg itself is required,
    # so take a package that is neither required nor in the closure, if this machine has one).
    outside = subprocess.run(["dpkg-query", "-W", "-f", "${Package} ${Priority}\n"], capture_output=True,
                             text=True, check=True).stdout.split("\n")
    for line in outside:
        fields = line.split()
        if len(fields) == 2 and fields[0] not in provided_packages():
            files = subprocess.run(["dpkg", "-L", fields[0]], capture_output=True, text=True).stdout.split()
            binary = next((f for f in files if f.startswith("/usr/bin/") and os.access(f, os.X_OK)), None)
            if binary:
                problem = check_provided("command", Path(binary).name, binary, "a test")
                assert problem and fields[0] in problem and "tools/debian-packages.txt" in problem, problem
                return
    pytest.skip("every installed package with a command is one set-up pulls in: nothing to try the check on")
