"""The exchange: the records that cross the wire and the one Python codec of ``docs/wire-format.md``.

A leaf package: it imports only the standard library and numpy, so the
coupler (the project's venv) and the YADE client (Debian's ``/usr/bin/python3``,
with the repository root on ``sys.path``) share it; ``tests/test_exchange.py``
checks that importing it loads nothing else.

- ``records``: ``ParticleStates``, ``HydroForces`` (one row per particle, numpy columns, SI);
- ``codec``: header, records as structured dtypes, verdicts, ``HELLO`` proof;
- ``errors``: ``CouplingError``, ``WireError`` (``field`` is the verdict);
- ``link``: a participant's socket connection to the coupler (``Link``);
- ``release``: over which steps ``run.release_time`` holds the free spheres (``held_over``).

``python3 -m workflow.exchange FILE...`` prints each file's verdict.
"""

from .codec import (
    FLAG_FINAL,
    FLAG_WRITE,
    FORCE_DTYPE,
    HEADER_DTYPE,
    HEADER_SIZE,
    MAGIC,
    MAX_ERROR_BYTES,
    MAX_HELLO_BYTES,
    MAX_PAYLOAD_BYTES,
    STATE_DTYPE,
    VERDICTS,
    VERSION,
    Header,
    Kind,
    Message,
    decode,
    decode_payload,
    encode_error,
    encode_forces,
    encode_hello,
    encode_state_records,
    encode_states,
    encode_stop,
    hello_proof,
    max_count,
    read_header,
    verdict,
)
from .errors import CouplingError, WireError
from .link import Link
from .records import FLAG_FIXED, HydroForces, ParticleStates
from .release import RELEASE_TOLERANCE, held_over

__all__ = [
    "FLAG_FINAL",
    "FLAG_WRITE",
    "FLAG_FIXED",
    "FORCE_DTYPE",
    "HEADER_DTYPE",
    "HEADER_SIZE",
    "MAGIC",
    "MAX_ERROR_BYTES",
    "MAX_HELLO_BYTES",
    "MAX_PAYLOAD_BYTES",
    "RELEASE_TOLERANCE",
    "STATE_DTYPE",
    "VERDICTS",
    "VERSION",
    "CouplingError",
    "Header",
    "HydroForces",
    "Kind",
    "Link",
    "Message",
    "ParticleStates",
    "WireError",
    "decode",
    "decode_payload",
    "encode_error",
    "encode_forces",
    "encode_hello",
    "encode_state_records",
    "encode_states",
    "encode_stop",
    "held_over",
    "hello_proof",
    "max_count",
    "read_header",
    "verdict",
]
