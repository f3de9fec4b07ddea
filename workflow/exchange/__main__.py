"""``python3 -m workflow.exchange FILE...``: the verdict of each file as one message, one per line.

The differential tests (``tests/test_fuzz_wire.py``) run it under Debian's
``/usr/bin/python3`` as well as the venv's, beside the C++ ``wireVerdict``.
"""

import sys

from .codec import verdict

for name in sys.argv[1:]:
    with open(name, "rb") as message:
        print(verdict(message.read()))
