"""Exceptions shared by the workflow modules.

Each one subclasses the standard exception it specialises, so callers that only
know the standard library can still catch it (a bad scene is a ``ValueError``,
a failed program is a ``subprocess.CalledProcessError``).
"""

from __future__ import annotations

import subprocess
from pathlib import Path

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
        lines = [line.strip() for line in self.log_tail.splitlines() if line.strip()]
        last = lines[-1] if lines else f"no output; see {self.log_path}"
        return f"{self.program} failed (exit {self.returncode}): {last}"


class CouplingError(RuntimeError):
    """The exchange between coupler and a participant broke the protocol."""


class PeerTimeout(CouplingError):
    """A receive from a participant did not complete within its timeout."""
