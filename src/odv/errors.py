"""The one exception type for bad input, carrying what the CLI prints on one line."""

from __future__ import annotations


class ParameterError(ValueError):
    """A parameter, config key or flag value is invalid.

    ``key`` names the field (dotted path in a scenario), ``problem`` states the rule that was
    broken, ``value`` is what was given. ``source`` is the file or flag it came from, filled in
    by the loader or the CLI. ``str(err)`` is ``[source: ]key: problem (got value)``.
    """

    def __init__(self, key: str, problem: str, value: object = None, source: str | None = None):
        self.key = key
        self.problem = problem
        self.value = value
        self.source = source
        super().__init__(self._text())

    def __reduce__(self) -> tuple:  # pickled with its fields (to a child process and back)
        return (ParameterError, (self.key, self.problem, self.value, self.source))

    def _text(self) -> str:
        head = f"{self.source}: " if self.source else ""
        got = "" if self.value is None else f" (got {_short(self.value)})"
        return f"{head}{self.key}: {self.problem}{got}"

    def within(self, prefix: str | None = None, source: str | None = None) -> ParameterError:
        """The same error seen from an enclosing section (``prefix.key``) or file."""
        key = f"{prefix}.{self.key}" if prefix else self.key
        return ParameterError(key, self.problem, self.value, source or self.source)


def _short(value: object) -> str:
    if isinstance(value, bool):  # as the file spells it
        return "true" if value else "false"
    text = repr(value) if isinstance(value, str) else str(value)
    text = " ".join(text.split())
    return text if len(text) <= 80 else text[:77] + "..."
