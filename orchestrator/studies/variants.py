"""The variants of a sweep: `--vary KEY=V1,V2,...` axes, their cartesian product, a safe folder
name for each variant and the hash of its resolved scenario (what decides whether a stored
run can be reused)."""

from __future__ import annotations

import hashlib
import itertools
import re
from dataclasses import dataclass, field
from typing import Any

from services.scene.errors import ScenarioError
from services.scene.load import parse_override

_SAFE = re.compile(r"[^A-Za-z0-9._=+-]+")
NAME_MAX = 120  # characters of a variant folder name (file systems allow 255 bytes)


@dataclass(frozen=True)
class Axis:
    """One varied key and its values, each as TOML text (what `--set KEY=VALUE` takes)."""

    key: str
    values: tuple[str, ...]


@dataclass
class Variant:
    """One combination of the axes' values."""

    index: int
    values: dict[str, str]  # key -> TOML text of the value
    extra: list[str] = field(default_factory=list)  # overrides every variant shares

    @property
    def overrides(self) -> list[str]:
        return [*self.extra, *(f"{k}={v}" for k, v in self.values.items())]

    def parsed(self) -> dict[str, Any]:
        """The varied values as Python values (numbers stay numbers in the table)."""
        return {k: parse_override(f"{k}={v}")[1] for k, v in self.values.items()}

    @property
    def name(self) -> str:
        return folder_name(self.values)


def split_values(text: str) -> list[str]:
    """Split "V1,V2,..." at the commas that are not inside brackets or quotes, so a value
    can be a TOML array ("[1, 2],[3, 4]") or a quoted string holding a comma."""
    out: list[str] = []
    depth, quote, start = 0, "", 0
    for i, ch in enumerate(text):
        if quote:
            if ch == quote and text[i - 1] != "\\":
                quote = ""
        elif ch in "\"'":
            quote = ch
        elif ch in "[{":
            depth += 1
        elif ch in "]}":
            depth -= 1
        elif ch == "," and depth == 0:
            out.append(text[start:i].strip())
            start = i + 1
    out.append(text[start:].strip())
    return out


def parse_axis(text: str) -> Axis:
    """`KEY=V1,V2,...` -> Axis; a clear ScenarioError (key `--vary`) when malformed."""
    if "=" not in text:
        raise ScenarioError("--vary", f"got {text!r}; expected KEY=V1,V2,... e.g. "
                            "mound.seaward_slope=1,2,3,4")
    key, raw = text.split("=", 1)
    key = key.strip()
    if not key or any(not p for p in key.split(".")):
        raise ScenarioError("--vary", f"got {text!r}; expected a dotted key before '='")
    values = split_values(raw)
    if any(v == "" for v in values):
        raise ScenarioError("--vary", f"got {text!r}; expected non-empty values between commas")
    if len(set(values)) != len(values):
        raise ScenarioError("--vary", f"got {text!r}; expected distinct values")
    return Axis(key, tuple(values))


def expand(axes: list[Axis], extra: list[str] | None = None) -> list[Variant]:
    """Every combination of the axes' values, the first axis varying slowest."""
    keys = [a.key for a in axes]
    if len(set(keys)) != len(keys):
        dup = sorted({k for k in keys if keys.count(k) > 1})
        raise ScenarioError("--vary", f"key {dup[0]} is varied twice; give its values once")
    combos = itertools.product(*(a.values for a in axes)) if axes else [()]
    return [Variant(i, dict(zip(keys, c, strict=True)), list(extra or []))
            for i, c in enumerate(combos)]


def folder_name(values: dict[str, str]) -> str:
    """A folder name for a variant that stays inside the sweep's folder whatever the values
    hold: characters other than letters, digits and . _ = + - become '_', no leading dot,
    at most NAME_MAX characters, and a short hash of the exact values so that two variants
    whose values sanitise alike still get distinct folders."""
    text = "__".join(f"{k}={v}" for k, v in values.items()) or "base"
    safe = _SAFE.sub("_", text).lstrip(".") or "v"
    digest = hashlib.sha256(repr(sorted(values.items())).encode()).hexdigest()[:8]
    if len(safe) > NAME_MAX - 9:
        safe = safe[: NAME_MAX - 9]
    return f"{safe}-{digest}"


def scenario_hash(resolved_toml: str) -> str:
    """sha256 of a resolved scenario's TOML text (output.dir blanked by the caller)."""
    return hashlib.sha256(resolved_toml.encode("utf-8")).hexdigest()
