"""Exceptions shared by the workflow modules.

Each one subclasses the standard exception it specialises, so callers that only
know the standard library can still catch it (a bad scene is a ``ValueError``,
a failed program is a ``subprocess.CalledProcessError``).
"""

from __future__ import annotations

import signal
import subprocess
from pathlib import Path

from workflow.exchange.errors import CouplingError

__all__ = ["SceneError", "ProgramFailed", "CouplingError", "PeerTimeout"]


class SceneError(ValueError):
    """Bad scene input, refused before anything is written or launched.

    ``str(error)`` is one line: ``"KEY: got VALUE; accepted: WHAT"``.
    """


class ProgramFailed(subprocess.CalledProcessError):
    """An external program (blockMesh, pimpleFoam, ...) exited with an error.

    Carries the program name, the path of its log and the last lines of that
    log; ``str(error)`` is one line ending with the last non-empty log line.
    """

    def __init__(
        self,
        program: str,
        returncode: int,
        cmd: object,
        log_path: Path,
        log_tail: str = "",
    ) -> None:
        super().__init__(returncode, cmd)
        self.program = program
        self.log_path = Path(log_path)
        self.log_tail = log_tail

    def __str__(self) -> str:
        if self.returncode is not None and self.returncode < 0:
            try:
                name = signal.Signals(-self.returncode).name
            except ValueError:
                name = f"signal {-self.returncode}"
            return f"{self.program} was killed by {name}; its log ends: {self.why()}"
        return f"{self.program} failed (exit {self.returncode}): {self.why()}"

    def why(self) -> str:
        """The log line that says why: the message under an error banner
        (OpenFOAM's ``--> FOAM FATAL ERROR``, ``ERROR:``), else the last line."""
        lines = [line.strip() for line in self.log_tail.splitlines() if line.strip()]
        if not lines:
            return f"no output; see {self.log_path}"
        for i, line in enumerate(lines):
            if "FATAL" in line and i + 1 < len(lines):
                return lines[i + 1]
            if line.startswith(("ERROR", "Error:")):
                return line
        return lines[-1]


class PeerTimeout(CouplingError):
    """A receive from a participant did not complete within its timeout."""
