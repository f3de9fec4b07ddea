"""Fake participants for the coupler's own tests (never used by a real run).

- ``fake_fluid.py``: a plain-Python program speaking the library's side of the
  wire protocol over every transport, answering FORCES = −c·v;
- ``participants.py``: ``FakeFluid`` (``OpenFOAMFluid`` launching that program)
  and a stand-in scene with just the attributes the coupler reads.
"""
