"""The one exception type of prrucal: everything a user can get wrong raises it."""

from __future__ import annotations

from pathlib import Path


class PrrucalError(Exception):
    """A problem the user can fix, stated in one line.

    ``where`` locates it: a file name, optionally with line and column (1-based), formatted
    as ``file:line:column: message``.
    """

    def __init__(
        self,
        message: str,
        path: str | Path | None = None,
        line: int | None = None,
        column: int | None = None,
    ) -> None:
        self.message = message
        self.path = None if path is None else str(path)
        self.line = line
        self.column = column
        super().__init__(self.__str__())

    def __str__(self) -> str:
        parts = [p for p in (self.path, self.line, self.column) if p is not None]
        where = ":".join(str(p) for p in parts)
        text = " ".join(self.message.split())
        return f"{where}: {text}" if where else text

    def located(self, path: str | Path, line: int | None = None,
                column: int | None = None) -> PrrucalError:
        """The same error, attributed to ``path`` (keeps a more precise location if set)."""
        return PrrucalError(
            self.message,
            self.path or path,
            self.line if self.line is not None else line,
            self.column if self.column is not None else column,
        )


class OptionError(PrrucalError):
    """A bad option value or combination (the command exits 2, as for a usage error); the
    message names the option."""
