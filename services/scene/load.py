"""Read a scenario TOML file (plus KEY=VALUE overrides) into a validated Scenario.

Every failure is a ScenarioError that names the key path, what was given and what was
expected: the CLI prints it and exits with status 2.
"""

from __future__ import annotations

import copy
import tomllib
from pathlib import Path
from typing import Any

from pydantic import ValidationError

from services.scene.errors import ScenarioError, ScenarioErrors
from services.scene.schema import Scenario, check_scenario


def _key_path(loc: tuple[Any, ...]) -> str:
    out = ""
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        else:
            out += ("." if out else "") + str(part)
    return out


def _short(value: Any, limit: int = 60) -> str:
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _from_validation_error(exc: ValidationError) -> list[ScenarioError]:
    errors = []
    for e in exc.errors():
        loc = tuple(p for p in e["loc"] if not (isinstance(p, str) and p.startswith("function-")))
        # pydantic adds the union member's class name to the location; drop it.
        loc = tuple(p for p in loc if not (isinstance(p, str) and p[:1].isupper()))
        key = _key_path(loc)
        kind = e["type"]
        if kind == "extra_forbidden":
            msg = f"unknown key (given {_short(e['input'])}); check its spelling"
        elif kind == "missing":
            msg = "missing: this key is required"
        else:
            text = e["msg"]
            for prefix in ("Input should be ", "Value error, "):
                if text.startswith(prefix):
                    text = text[len(prefix):]
            msg = f"got {_short(e['input'])}; expected {text}"
        errors.append(ScenarioError(key, msg))
    return errors


def parse_override(text: str) -> tuple[list[str], Any]:
    """Parse "a.b.c=VALUE"; VALUE is read as TOML (numbers, booleans, arrays), else a string."""
    if "=" not in text:
        raise ScenarioError("--set", f"got {text!r}; expected KEY=VALUE, e.g. dda.time_step_s=1e-4")
    key, raw = text.split("=", 1)
    key = key.strip()
    if not key or any(not p for p in key.split(".")):
        raise ScenarioError("--set", f"got {text!r}; expected a dotted key before '='")
    try:
        value = tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw
    return key.split("."), value


def apply_overrides(data: dict[str, Any], overrides: list[str]) -> dict[str, Any]:
    """Return a copy of the raw TOML data with each KEY=VALUE set."""
    data = copy.deepcopy(data)
    for text in overrides:
        path, value = parse_override(text)
        node = data
        for part in path[:-1]:
            nxt = node.setdefault(part, {})
            if not isinstance(nxt, dict):
                raise ScenarioError(".".join(path), f"cannot set inside {part!r}: not a table")
            node = nxt
        node[path[-1]] = value
    return data


def scenario_from_data(data: dict[str, Any], source: str = "") -> Scenario:
    """Validate raw TOML data; raise ScenarioErrors listing every problem."""
    try:
        sc = Scenario.model_validate(data)
    except ValidationError as exc:
        raise ScenarioErrors(_from_validation_error(exc), source) from None
    errs = check_scenario(sc)
    if errs:
        raise ScenarioErrors(errs, source)
    return sc


def read_scenario_text(path: str | Path) -> str:
    p = Path(path)
    if not p.exists():
        raise ScenarioError("", f"scenario file not found: {p}")
    if p.is_dir():
        raise ScenarioError("", f"expected a scenario TOML file, got a directory: {p}")
    try:
        return p.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ScenarioError("", f"cannot read scenario file {p}: {exc}") from None


def parse_scenario_text(text: str, source: str = "", overrides: list[str] | None = None):
    """TOML text (+ overrides) -> Scenario."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError("", f"invalid TOML: {exc}", source) from None
    if overrides:
        data = apply_overrides(data, overrides)
    return scenario_from_data(data, source)


def load_scenario(path: str | Path, overrides: list[str] | None = None) -> Scenario:
    """Read and validate a scenario file."""
    text = read_scenario_text(path)
    return parse_scenario_text(text, str(path), overrides)


def scenario_to_toml(sc) -> str:
    """The resolved scenario (after overrides and defaults) as TOML text that loads back to an
    equal Scenario: what a remote unit or a replay rebuilds its scene from."""
    import tomli_w

    return tomli_w.dumps(sc.model_dump(mode="json", exclude_none=True))
