"""Reading user files and reporting their mistakes: YAML in, located InputErrors out.

Task files, scenario files, team files and fault specs all come from users, so every loader shares the
same rules: a file is read safely (size-bounded, regular files only, UTF-8, YAML's plain data only with
no key given twice), and every mistake becomes one :class:`~multi_robot_task_tree.errors.InputError`
naming the file, the place inside it (``robots.pr2.gripper_start``) and the reason, with the nearest
known word for a typo. The loaders (``tree/loader.py``, ``scenario.py``, ``peers/team.py``) keep only
what their files mean.

Why not a schema library (jsonschema, pydantic)? What these files can get wrong is mostly not their
shape but their meaning (a place off the table, two places 3 cm apart, a ``can_do`` that names no
object, a leaf twice in a tree), which a schema does not express; for the shape, the libraries' own
messages ("'x' is not of type 'number'", no "did you mean") would have to be translated back into this
format, so the code would not get smaller and one more dependency would ship.
"""

from __future__ import annotations

import difflib
import os
import re
import stat

import yaml

from multi_robot_task_tree.errors import InputError

MAX_FILE_BYTES = 1_000_000

IDENTIFIER = re.compile(r"[A-Za-z_][A-Za-z0-9_]{0,63}")  # object names
NAME = re.compile(r"[A-Za-z0-9_.-]{1,64}")  # task and scenario names


def read_yaml(path: str) -> object:
    """Read a YAML file safely; every failure (missing, unreadable, not YAML) becomes an InputError."""
    file = str(path)
    try:
        mode = os.stat(path).st_mode
        if stat.S_ISDIR(mode):
            raise InputError(file, "", "is a directory, not a file")
        if not stat.S_ISREG(mode):  # a FIFO or a device would block the reader or never end
            raise InputError(file, "", "is not a regular file")
        with open(path, "rb") as stream:
            raw = stream.read(MAX_FILE_BYTES + 1)
    except FileNotFoundError:
        raise InputError(file, "", "no such file") from None
    except OSError as err:
        raise InputError(file, "", f"cannot read the file: {err.strerror or err}") from None
    if len(raw) > MAX_FILE_BYTES:
        raise InputError(file, "", f"the file is too large: more than {MAX_FILE_BYTES} bytes")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as err:
        raise InputError(file, "", f"not a UTF-8 text file (bad byte at offset {err.start})") from None
    return parse_yaml_text(text, file)


def parse_yaml_text(text: str, file: str | None = None) -> object:
    """``yaml.safe_load`` with its errors turned into InputError (with line and column where YAML gives them)."""
    try:
        return yaml.load(text, Loader=_UniqueKeySafeLoader)  # a SafeLoader subclass: plain data only
    except yaml.MarkedYAMLError as err:
        mark = err.problem_mark or err.context_mark
        where = f"line {mark.line + 1}, column {mark.column + 1}: " if mark is not None else ""
        problem = err.problem or err.context or "syntax error"
        raise InputError(file, "", f"not YAML: {where}{problem}") from None
    except yaml.YAMLError as err:
        raise InputError(file, "", f"not YAML: {one_line(str(err))}") from None
    except RecursionError:
        raise InputError(file, "", "not YAML this loader accepts: nested too deeply") from None
    except Exception as err:  # a backstop: PyYAML is third-party code run on user input
        raise InputError(
            file, "", f"not YAML this loader accepts: {one_line(str(err)) or type(err).__name__}"
        ) from None


class _UniqueKeySafeLoader(yaml.SafeLoader):
    """yaml.SafeLoader (plain data only, no Python objects) that refuses a key given twice.

    Plain safe_load keeps the last of two equal keys without a word, so ``name: a`` then ``name: b``
    or two ``THEN:`` keys would silently lose half of what the user wrote.
    """

    def construct_object(self, node: yaml.Node, deep: bool = False) -> object:
        # PyYAML's constructors raise plain ValueError/IndexError for '!!int abc', a bare '!!int' or the
        # date 2001-02-30; turning them into a YAML error here keeps the line and column for the user.
        try:
            return super().construct_object(node, deep=deep)
        except (yaml.YAMLError, RecursionError):
            raise
        except Exception as err:  # third-party code run on user input: any failure is the input's
            tag = node.tag.replace("tag:yaml.org,2002:", "!!")
            value = f" {show(node.value)}" if isinstance(node, yaml.ScalarNode) else ""
            reason = one_line(str(err)) or type(err).__name__
            raise yaml.constructor.ConstructorError(
                None, None, f"cannot make a {tag} of{value}: {reason}", node.start_mark
            ) from None

    def construct_mapping(self, node: yaml.MappingNode, deep: bool = False) -> dict:
        seen: dict[object, yaml.Node] = {}
        for key_node, _ in node.value:
            if not isinstance(key_node, yaml.ScalarNode):
                continue  # the base class reports unhashable keys
            key = self.construct_object(key_node, deep=deep)
            if key in seen:
                first = seen[key].start_mark.line + 1
                raise yaml.constructor.ConstructorError(
                    None,
                    None,
                    f"the key {show(key)} appears twice (first on line {first})",
                    key_node.start_mark,
                )
            seen[key] = key_node
        return super().construct_mapping(node, deep=deep)


def check_keys(
    data: dict, file: str | None, path: str, required: tuple[str, ...], optional: tuple[str, ...] = ()
) -> None:
    """Refuse missing and unknown keys of a mapping, suggesting the nearest known key for a typo."""
    known = (*required, *optional)
    for key in data:
        if key not in known:
            expected = ", ".join(known)
            raise InputError(
                file,
                join(path, key),
                f"unknown key {show(key)}{did_you_mean(key, known)}; expected {expected}",
            )
    for key in required:
        if key not in data:
            raise InputError(file, path, f"missing key {show(key)}")


def name_and_description(data: dict, file: str | None, kind: str) -> tuple[str, str]:
    """A task or scenario file's ``name`` (1 to 64 of :data:`NAME`'s characters) and its optional
    ``description`` ("" when there is none); ``kind`` ("task", "scenario") is what the message calls it."""
    name = data["name"]
    if not isinstance(name, str) or not NAME.fullmatch(name):
        raise InputError(
            file,
            "name",
            f"the {kind} name must be 1 to 64 letters, digits, '_', '.' or '-', got {describe(name)}",
        )
    description = data.get("description", "")
    if not isinstance(description, str):
        raise InputError(file, "description", f"must be a string, got {describe(description)}")
    return name, description


def join(path: str, key: object) -> str:
    text = key if isinstance(key, str) else show(key)
    return f"{path}.{text}" if path else text


def did_you_mean(word: object, choices) -> str:
    """' (did you mean 'X'?)' for a near miss, case-insensitively; '' when nothing is close."""
    if not isinstance(word, str):
        return ""
    by_lower = {choice.lower(): choice for choice in choices}
    close = difflib.get_close_matches(word.lower(), list(by_lower), n=1, cutoff=0.6)
    return f" (did you mean {show(by_lower[close[0]])}?)" if close else ""


def show(value: object, limit: int = 60) -> str:
    """A short repr for messages: long or nested values must not flood the terminal."""
    try:
        text = repr(value)
    except (RecursionError, ValueError):  # self-referencing data from YAML anchors
        text = f"<{type(value).__name__}>"
    return text if len(text) <= limit else text[: limit - 3] + "..."


def describe(value: object) -> str:
    """The kind of a YAML value in the user's words, with the value itself."""
    names = {
        dict: "a mapping",
        list: "a list",
        str: "a string",
        bool: "a boolean",
        int: "a number",
        float: "a number",
    }
    if value is None:
        return "nothing (null)"
    kind = names.get(type(value), f"a {type(value).__name__}")
    return f"{kind} {show(value)}"


def one_line(text: str) -> str:
    return " ".join(text.split())[:200]
