"""The exceptions of the exchange: a broken protocol, and a malformed message."""

from __future__ import annotations

__all__ = ["CouplingError", "WireError"]


class CouplingError(RuntimeError):
    """The exchange between coupler and a participant broke the protocol.

    ``workflow.errors`` re-exports it (with ``PeerTimeout``, a subclass);
    the YADE client raises it as its ``ClientError``.
    """


class WireError(CouplingError):
    """A message that breaks the wire format; ``field`` is its verdict.

    ``field`` is one of ``VERDICTS`` (``docs/wire-format.md``, "Verdicts"),
    or, above the codec, ``kind``/``step``/``time``/``count`` of a
    well-formed message the receiver did not wait for.
    """

    def __init__(self, field: str, text: str) -> None:
        super().__init__(f"wire format: {field}: {text}")
        self.field = field
