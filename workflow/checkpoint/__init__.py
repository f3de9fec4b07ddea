"""Checkpoints, resume and the run-directory lock (docs/reliability.md, "Checkpoints and resume").

- ``store``: ``RUN/checkpoints/step-<n>/``, written atomically, verified by its manifest, rotated;
- ``state``: the coupler's counters and next states in a checkpoint;
- ``writer``: a checkpoint built at the end of step n and sealed once the fluid wrote step n;
- ``schedule``: which steps are checkpointed (``run.checkpoint``, signals);
- ``foam_times``: OpenFOAM's time directories of a step, copied and restored;
- ``resume``: ``entrain run --resume RUN_DIR``: the checks, and the run directory put back;
- ``runlock``: ``RUN/.entrain-lock``, held for a run's life.
"""

from .runlock import LOCK_NAME, RunLock, acquire
from .schedule import Schedule
from .state import CouplerState
from .store import Checkpoint, latest, verify
from .writer import CheckpointWriter

__all__ = [
    "LOCK_NAME", "RunLock", "acquire", "Schedule", "CouplerState", "Checkpoint", "latest", "verify",
    "CheckpointWriter",
]
