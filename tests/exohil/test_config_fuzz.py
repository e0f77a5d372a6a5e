"""Fuzz ``exohil check`` with mutated shipped configs: exit 0 or 2, one line, never a traceback.

Every shipped config (``config/*.yaml``, ``config/templates/*.yaml``) is mutated the ways a
hand-edited file goes wrong: a key dropped, a value of another type, a huge, tiny, negative,
NaN or infinite number, an integer of hundreds of digits, a section replaced by garbage, and
the YAML text itself broken (characters inserted, deleted or cut off). ``check`` runs
in-process (``main(["check", file])``). Whatever the mutation, the verdict is OK (exit 0) or
exactly one line on stderr starting with the dotted key or ``file:line:col:`` (exit 2).
"""

import contextlib
import copy
import io
import math
import re
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
import yaml
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from exohil.cli import main

REPO_ROOT = Path(__file__).resolve().parents[2]
SHIPPED = sorted((REPO_ROOT / "config").glob("*.yaml")) + sorted(
    p
    for p in (REPO_ROOT / "config" / "templates").glob("*.yaml")
    if not p.name.endswith(".calibration.yaml")  # calibration files, not configs
)

pytestmark = pytest.mark.slow  # fuzzing, each over a second

_QUOTED = "|".join((r"'(?:[^'\\\n]|\\.)*'", r'"(?:[^"\\\n]|\\.)*"'))
"""A Python string literal as ``repr`` writes it (a key that is no identifier)."""
_SEGMENT = rf"\[(?:{_QUOTED}|[^\]'\"\n]*)\]"
KEY_LINE = re.compile(rf"(?:[A-Za-z_]\w*|{_SEGMENT})(?:\.[A-Za-z_]\w*|{_SEGMENT})*: \S")

#: Values a mutation puts in place of another: other types, extremes, long integers.
ODD_VALUES = st.one_of(
    st.sampled_from(
        [
            None,
            True,
            0,
            -1,
            1,
            255,
            256,
            2**63,
            -(2**63) - 1,
            10**400,
            -(10**400),
            0.0,
            -0.0,
            1e-300,
            -1e300,
            1e300,
            1e12,
            -1e12,
            math.nan,
            math.inf,
            -math.inf,
            "",
            "x",
            "1e300",
            [],
            [1],
            [1.0, 2.0, 3.0],
            {},
            {"x": 1},
        ]
    ),
    st.integers(),
    st.floats(),
    st.text(max_size=8),
    st.lists(st.floats(allow_nan=True), max_size=3),
)


def _paths(node: object, prefix: tuple[Any, ...] = ()) -> Iterator[tuple[Any, ...]]:
    """Every key and list index under ``node``, as a path of keys/indices."""
    items: list[tuple[Any, Any]] = []
    if isinstance(node, dict):
        items = list(node.items())
    elif isinstance(node, list):
        items = list(enumerate(node))
    for key, value in items:
        yield (*prefix, key)
        yield from _paths(value, (*prefix, key))


def _load(path: Path) -> dict[str, Any]:
    data: dict[str, Any] = yaml.safe_load(path.read_text(encoding="utf-8"))
    if "extends" in data:  # absolute, so the mutated copy may live anywhere
        data["extends"] = str((path.parent / data["extends"]).resolve())
    return data


SHIPPED_DATA = {path: _load(path) for path in SHIPPED}


def _check(text: str) -> tuple[Path, int, str]:
    """``exohil check`` on ``text`` (in-process): the file, exit code and stderr."""
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "mutated.yaml"
        path.write_text(text, encoding="utf-8", errors="surrogatepass")
        out, err = io.StringIO(), io.StringIO()
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            code = main(["check", str(path)])
        return path, code, err.getvalue()


def _assert_one_verdict(path: Path, code: int, stderr: str) -> None:
    assert code in (0, 2), stderr
    assert "Traceback" not in stderr
    if code == 2:
        lines = stderr.splitlines()
        assert len(lines) == 1 and stderr.endswith("\n"), stderr
        line = lines[0]
        located = re.match(rf"{re.escape(str(path))}:\d+:\d+: \S", line)
        assert located or KEY_LINE.match(line), line


def _mutate(data: dict[str, Any], draw: st.DrawFn) -> dict[str, Any]:
    paths = list(_paths(data))
    target = draw(st.sampled_from(paths))
    *parents, last = target
    node: Any = data
    for key in parents:
        node = node[key]
    if draw(st.booleans()):
        del node[last]  # drop the key (or list item)
    else:
        node[last] = copy.deepcopy(draw(ODD_VALUES))  # the pool's lists are shared
    return data


@settings(
    max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow], derandomize=True
)
@given(st.sampled_from(SHIPPED), st.data())
def test_check_on_a_mutated_config_exits_0_or_2_with_one_line(
    path: Path, data: st.DataObject
) -> None:
    """One to three mutations of a shipped config's values (drop a key, another type, an
    extreme number): exit 0, or exit 2 with one line naming the key."""
    mutated = yaml.safe_load(yaml.safe_dump(SHIPPED_DATA[path]))
    for _ in range(data.draw(st.integers(1, 3))):
        if not list(_paths(mutated)):
            break
        mutated = _mutate(mutated, data.draw)
    path, code, stderr = _check(yaml.safe_dump(mutated, allow_unicode=True))
    event(f"exit {code}")
    _assert_one_verdict(path, code, stderr)


@settings(
    max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow], derandomize=True
)
@given(
    st.sampled_from(SHIPPED),
    st.integers(0, 10**6),
    st.integers(0, 40),
    st.text(alphabet=st.sampled_from([*"[]{}:,-&*!|>'\"#%@` \t\n\\?", "\x00", "ä"]), max_size=6),
)
def test_check_on_broken_yaml_exits_2_with_file_line_col(
    path: Path, where: int, delete: int, insert: str
) -> None:
    """The shipped text with characters deleted and YAML punctuation inserted at one place,
    or cut off there: exit 0 (still valid) or one line, ``file:line:col:`` or a key."""
    text = path.read_text(encoding="utf-8")
    text = text.replace("extends: ", f"extends: {path.parent}/", 1)
    at = where % (len(text) + 1)
    path, code, stderr = _check(text[:at] + insert + text[at + delete :])
    event(f"exit {code}")
    _assert_one_verdict(path, code, stderr)


@pytest.mark.parametrize(
    "text",
    [
        "", "~\n", "[1, 2]\n", "just text\n", "safety: [\n", "a: b: c\n", "{\n", "\x00",
        "safety: {d_hat_max: " + "9" * 5000 + "}\n", "[" * 5000, "a: &a [*a]\nscenario: *a\n",
        "? [a, b]\n: 1\n", "safety: !!python/object:os.system x\n", "\t- x\n",
        "scenario: {duration_s: !!binary aGVsbG8=}\n", "scenario: {duration_s: 2001-12-14}\n",
    ],
)  # fmt: skip
def test_check_on_garbage_exits_2_with_one_line(text: str) -> None:
    """Garbage that is not a config at all: exit 2, one line, never a traceback."""
    path, code, stderr = _check(text)
    assert code == 2
    _assert_one_verdict(path, code, stderr)
