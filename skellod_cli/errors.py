"""One exception base; each subclass carries the exit code SPEC.md gives its failure class."""

from __future__ import annotations

import difflib


class SkellodError(Exception):
    """A failure the user can act on. `file` names the input it concerns, `hint` the next step."""

    exit_code = 2

    def __init__(self, message: str, file: str | None = None, hint: str | None = None):
        super().__init__(message)
        self.message = message
        self.file = file
        self.hint = hint

    def line(self) -> str:
        where = f"{self.file}: " if self.file else ""
        return f"skellod: error: {where}{self.message}"


class InputError(SkellodError):
    """The input asset cannot be read or is malformed (exit 2)."""

    exit_code = 2


class ConfigError(SkellodError):
    """The sidecar YAML is invalid; `problems` lists every finding as (line, text)."""

    exit_code = 2

    def __init__(self, problems: list[tuple[int | None, str]], file: str | None = None,
                 hint: str | None = None):
        self.problems = problems
        first = problems[0]
        message = _located(first)
        if len(problems) > 1:
            message += f" (and {len(problems) - 1} more problem{'s' if len(problems) > 2 else ''})"
        super().__init__(message, file, hint)

    def lines(self) -> list[str]:
        where = f"{self.file}: " if self.file else ""
        return [f"skellod: error: {where}{_located(p)}" for p in self.problems]


class UnreadableConfig(ConfigError):
    """The sidecar is refused as a whole before its content is read: too large, not a regular
    file, not UTF-8, not YAML, nested too deep, expanding aliases past a bound, or naming a
    YAML tag (such as one that would construct Python objects). Nothing in it is used; every
    command, `validate` too, treats the sidecar as unreadable (exit 2)."""


def _located(problem: tuple[int | None, str]) -> str:
    line, text = problem
    return text if line is None else f"line {line}: {text}"


class UsageError(SkellodError):
    """Options that contradict each other or the input (exit 2)."""

    exit_code = 2


class WriteError(SkellodError):
    """An output cannot be written (exit 3)."""

    exit_code = 3


class Unsupported(InputError):
    """A valid glTF feature skellod does not handle, such as Draco compression (exit 2)."""


def did_you_mean(word: str, choices, n: int = 1, cutoff: float = 0.6) -> str:
    """"; did you mean 'x'?" with the closest of `choices` (up to n), or "" when none is close."""
    close = difflib.get_close_matches(word, list(dict.fromkeys(choices)), n=n, cutoff=cutoff)
    return f"; did you mean {', '.join(repr(c) for c in close)}?" if close else ""
