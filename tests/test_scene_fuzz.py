"""Property test: random mutations of the paper scenario (types, values, removed and added
keys) never produce a traceback: `cosim scene` either builds the scene (exit 0) or explains
the problem (exit 2)."""

from __future__ import annotations

import os
import tomllib
from pathlib import Path

import tomli_w
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from orchestrator.cli import main

ROOT = Path(__file__).resolve().parents[1]
BASE = tomllib.loads((ROOT / "scenarios" / "paper-caisson.toml").read_text())


def _paths(node, prefix=()):
    for k, v in node.items():
        yield (*prefix, k)
        if isinstance(v, dict):
            yield from _paths(v, (*prefix, k))


PATHS = sorted(_paths(BASE))

values = st.one_of(
    st.booleans(),
    st.integers(min_value=-10**6, max_value=10**6),
    st.floats(allow_nan=True, allow_infinity=True),
    st.floats(min_value=-1e3, max_value=1e3),
    st.text(max_size=8),
    st.lists(st.floats(min_value=-300, max_value=300), max_size=7),
    st.dictionaries(st.text(min_size=1, max_size=5), st.integers(), max_size=2),
)

mutation = st.one_of(
    st.tuples(st.just("set"), st.sampled_from(PATHS), values),
    st.tuples(st.just("scale"), st.sampled_from(PATHS), st.floats(min_value=-3, max_value=3)),
    st.tuples(st.just("drop"), st.sampled_from(PATHS), st.none()),
    st.tuples(st.just("add"), st.sampled_from(PATHS), st.text(min_size=1, max_size=6)),
)


def _apply(data: dict, op: str, path: tuple, arg) -> None:
    node = data
    for k in path[:-1]:
        node = node.get(k)
        if not isinstance(node, dict):
            return
    key = path[-1]
    if op == "set":
        node[key] = arg
    elif op == "scale":
        if isinstance(node.get(key), int | float) and not isinstance(node.get(key), bool):
            node[key] = node[key] * arg
    elif op == "drop":
        node.pop(key, None)
    elif op == "add":
        target = node.get(key)
        if isinstance(target, dict):
            target[arg] = 1.0
        else:
            node[arg + "_x"] = 1.0


@settings(
    max_examples=int(os.environ.get("FUZZ_EXAMPLES", "150")),
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture],
)
@given(st.lists(mutation, min_size=1, max_size=4))
def test_mutated_scenarios_never_crash(tmp_path_factory, capsys, mutations) -> None:
    data = tomllib.loads(tomli_w.dumps(BASE))
    for op, path, arg in mutations:
        _apply(data, op, path, arg)
    path = tmp_path_factory.mktemp("fuzz") / "s.toml"
    try:
        path.write_text(tomli_w.dumps(data))
    except (TypeError, ValueError):
        return  # not representable as TOML
    rc = main(["scene", str(path)])
    out = capsys.readouterr()
    assert rc in (0, 2), out.err
    if rc == 2:
        assert out.err.startswith("cosim scene: error:"), out.err
        assert "Traceback" not in out.err
