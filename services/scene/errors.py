"""The one error type a user sees for a bad scenario: it names the key, what was given and
what was expected. The CLI prints it and exits with status 2, without a traceback."""

from __future__ import annotations


class ScenarioError(Exception):
    """A scenario the tool cannot run. `key` is the dotted key path (e.g. "armour.size_m")."""

    def __init__(self, key: str, message: str, source: str = "") -> None:
        self.key = key
        self.message = message
        self.source = source
        super().__init__(self.__str__())

    def __str__(self) -> str:
        where = f"{self.source}: " if self.source else ""
        key = f"[{self.key}] " if self.key else ""
        return f"{where}{key}{self.message}"


class ScenarioErrors(ScenarioError):
    """Several problems found at once (all listed, the first one's key is `key`)."""

    def __init__(self, errors: list[ScenarioError], source: str = "") -> None:
        self.errors = errors
        first = errors[0]
        super().__init__(first.key, first.message, source)

    def __str__(self) -> str:
        where = f"{self.source}: " if self.source else ""
        if len(self.errors) == 1:
            e = self.errors[0]
            return f"{where}[{e.key}] {e.message}" if e.key else f"{where}{e.message}"
        lines = [f"{where}{len(self.errors)} problems in the scenario:"]
        lines += [f"  [{e.key}] {e.message}" if e.key else f"  {e.message}" for e in self.errors]
        return "\n".join(lines)
