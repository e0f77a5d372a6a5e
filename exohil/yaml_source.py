"""Read one YAML file with ``yaml.safe_load``; every failure is one line naming the file.

Syntax errors say where, compiler style: ``file:line:col: invalid YAML: what`` (1-based line
and column, as editors count). A key given twice in one mapping is such an error too (plain
``safe_load`` keeps the last one silently: a second ``drives:`` section would drop the first).
Used for config files and the motor presets files.
"""

from pathlib import Path

import yaml

from exohil.config_loader import show_path
from exohil.errors import ConfigError


class _UniqueKeyLoader(yaml.SafeLoader):
    """``yaml.SafeLoader`` that refuses a mapping key given twice."""

    def construct_mapping(self, node: yaml.MappingNode, deep: bool = False) -> dict[object, object]:
        seen: dict[object, yaml.Node] = {}
        for key_node, _ in node.value:
            key = self.construct_object(key_node, deep=True)
            try:
                first = seen.get(key)
            except TypeError:  # an unhashable key: the base class reports it
                break
            if first is not None:
                raise yaml.constructor.ConstructorError(
                    "while constructing a mapping",
                    node.start_mark,
                    f"duplicate key {key!r} (first at line {first.start_mark.line + 1})",
                    key_node.start_mark,
                )
            seen[key] = key_node
        return super().construct_mapping(node, deep=deep)


def _one_line(text: str) -> str:
    return " ".join(text.split())


def _syntax_error(path: Path, text: str, exc: yaml.YAMLError) -> str:
    """``file:line:col: invalid YAML: problem (context)`` for a PyYAML error."""
    if isinstance(exc, yaml.MarkedYAMLError) and exc.problem_mark is not None:
        mark = exc.problem_mark
        line, column = mark.line + 1, mark.column + 1
        what = _one_line(exc.problem or exc.context or "syntax error")
        context_mark = exc.context_mark
        if exc.problem and exc.context and context_mark is not None:
            what += (
                f" ({_one_line(exc.context)} at line {context_mark.line + 1},"
                f" column {context_mark.column + 1})"
            )
    elif isinstance(exc, yaml.reader.ReaderError):
        before = text[: exc.position]
        line = before.count("\n") + 1
        column = exc.position - (before.rfind("\n") + 1) + 1
        what = f"{_one_line(str(exc.reason))}: character {exc.character!r}"
    else:
        line, column, what = 1, 1, _one_line(str(exc))
    return f"{show_path(path)}:{line}:{column}: invalid YAML: {what}"


def read_yaml(path: Path, key: str = "") -> object:
    """The document in ``path`` as ``yaml.safe_load`` returns it (a key given twice refused).

    Args:
        path: The file.
        key: Dotted config key that named the file (empty: the config file itself).

    Raises:
        ConfigError: with ``key``: the file cannot be read, or is no valid YAML (one line,
            ``file:line:col: ...``).
    """
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, ValueError) as exc:  # ValueError: a NUL in the name, or not UTF-8
        reason = exc.strerror if isinstance(exc, OSError) else _one_line(str(exc))
        raise ConfigError(key, f"{show_path(path)}: cannot read: {reason}") from exc
    try:
        return yaml.load(text, Loader=_UniqueKeyLoader)  # a SafeLoader: no arbitrary objects
    except yaml.YAMLError as exc:
        raise ConfigError(key, _syntax_error(path, text, exc)) from exc
    except ValueError as exc:  # an integer of more than 4300 digits (int() refuses it)
        raise ConfigError(
            key, f"{show_path(path)}:1:1: invalid YAML: {_one_line(str(exc))}"
        ) from exc
    except RecursionError as exc:
        raise ConfigError(key, f"{show_path(path)}:1:1: invalid YAML: nested too deeply") from exc
