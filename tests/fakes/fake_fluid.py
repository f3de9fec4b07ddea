"""A fake fluid: the library's side of docs/wire-format.md in plain Python.

Started by the coupler in place of pimpleFoam (tests only). It reads
ENTRAIN_EXCHANGE and ENTRAIN_TOKEN, sends HELLO, and answers every STATES(n)
with FORCES(n) of a linear drag, force = −c·v and torque = −c·ω, so tests can
check the numbers; slip_rms is the step number × 1e-6. It exits 0 after the
FINAL step or on STOP.

Modes (to test the coupler's failure handling):
  --crash-at K    print a reason to stderr and exit 3 on receiving STATES(K)
  --hang-at K     sleep forever on receiving STATES(K)
  --bad-token     send HELLO with a wrong token (exit 2 once it is refused)
  --retry         with --bad-token: after the refusal, try again with the right one
  --garbage       answer STATES(1) with bytes that are not a message
  --nan-at K      answer STATES(K) with a NaN force (a diverged solver)
  --courant C     report the Courant number C dt(n) / dt(1) in FORCES(n) (default 0:
                  none), as a flow of constant speed would
  --grandchild    start a long-sleeping child first (to test group killing)
  --pid-file P    append this process's pid (and the grandchild's) to P
  --compute-s S   sleep S seconds per step before answering (a fluid's compute time)

Checkpoints as pimpleFoam and the library make them: STATES(n) with WRITE makes
it write the time directory of step n in its working directory (the case),
``<t(n)>/uniform/time`` (``index n;``) and a field file ``U`` of the states, once
STATES(n + 1) has come (pimpleFoam's write is at the end of step n, after the
library received STATES(n + 1)). It starts after the step of the latest such
directory it finds (a resumed run) and writes that step's ``U`` into its log.
"""

from __future__ import annotations

import argparse
import os
import socket
import subprocess
import sys
import time
from pathlib import Path

from workflow import exchange
from workflow.exchange import HydroForces

PATIENCE_S = 30.0  # the fake's own receive timeout: it never waits forever either


class SocketEnd:
    def __init__(self, address: str) -> None:
        scheme, _, rest = address.partition(":")
        if scheme == "unix":
            self.sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
            self.sock.connect(rest)
        else:
            host, _, port = rest.rpartition(":")
            self.sock = socket.create_connection((host, int(port)))
        self.sock.settimeout(PATIENCE_S)

    def send(self, name: str, message: bytes) -> None:
        self.sock.sendall(message)

    def _exact(self, size: int) -> bytes:
        chunks, got = [], 0
        while got < size:
            chunk = self.sock.recv(size - got)
            if not chunk:
                raise EOFError("the coupler closed the connection")
            chunks.append(chunk)
            got += len(chunk)
        return b"".join(chunks)

    def receive(self, names: list[str], patience: float = PATIENCE_S) -> exchange.Message:
        self.sock.settimeout(patience)
        header = self._exact(exchange.HEADER_SIZE)
        return exchange.decode(header + self._exact(exchange.read_header(header).payload_bytes))

    def close(self) -> None:
        self.sock.close()


class FileEnd:
    def __init__(self, directory: str) -> None:
        self.directory = Path(directory)

    def send(self, name: str, message: bytes) -> None:
        temporary = self.directory / f".{name}.tmp"
        temporary.write_bytes(message)
        os.replace(temporary, self.directory / name)

    def receive(self, names: list[str], patience: float = PATIENCE_S) -> exchange.Message:
        deadline = time.monotonic() + patience
        while time.monotonic() < deadline:
            for name in names:
                path = self.directory / name
                if path.exists():
                    data = path.read_bytes()
                    path.unlink()
                    return exchange.decode(data)
            time.sleep(0.002)
        raise EOFError(f"no {names[0]} within {patience} s")

    def close(self) -> None:
        pass


def connect(address: str) -> SocketEnd | FileEnd:
    if address.startswith("file:"):
        return FileEnd(address[len("file:"):])
    return SocketEnd(address)


def hello_text(address: str, token: str, side: str) -> str:
    """What a HELLO carries: the token over a socket, its HMAC proof over files."""
    return exchange.hello_proof(token, side, address) if address.startswith("file:") else token


def handshake(address: str, token: str, patience: float) -> SocketEnd | FileEnd | None:
    """HELLO both ways; None if the coupler refused the token."""
    end = connect(address)
    end.send("hello-library.bin", exchange.encode_hello(hello_text(address, token, "library")))
    try:
        reply = end.receive(["hello-coupler.bin"], patience)
    except (EOFError, OSError):
        end.close()
        return None
    if reply.kind is not exchange.Kind.HELLO or reply.text != hello_text(address, token, "coupler"):
        sys.exit(f"fake fluid: bad HELLO reply {reply}")
    return end


def main() -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument("--drag", type=float, default=0.5, help="c in force = -c v, N s/m")
    parser.add_argument("--crash-at", type=int)
    parser.add_argument("--hang-at", type=int)
    parser.add_argument("--bad-token", action="store_true")
    parser.add_argument("--retry", action="store_true")
    parser.add_argument("--garbage", action="store_true")
    parser.add_argument("--nan-at", type=int)
    parser.add_argument("--courant", type=float, default=0.0)
    parser.add_argument("--grandchild", action="store_true")
    parser.add_argument("--pid-file", type=Path)
    parser.add_argument("--compute-s", type=float, default=0.0)
    options = parser.parse_args()

    pids = [os.getpid()]
    if options.grandchild:
        pids.append(subprocess.Popen([sys.executable, "-c", "import time; time.sleep(600)"]).pid)
    if options.pid_file:
        with open(options.pid_file, "a") as pid_file:
            pid_file.write("".join(f"{pid}\n" for pid in pids))

    address, token = os.environ["ENTRAIN_EXCHANGE"], os.environ["ENTRAIN_TOKEN"]
    print(f"fake fluid: connecting to {address}", flush=True)
    if options.bad_token:
        if handshake(address, "f" * 32 if token != "f" * 32 else "e" * 32, patience=1.0):
            print("fake fluid: a wrong token was accepted", file=sys.stderr)
            return 4
        print("fake fluid: HELLO with a wrong token refused", flush=True)
        if not options.retry:
            print("fake fluid: giving up after the refused HELLO", file=sys.stderr)
            return 2
    end = handshake(address, token, PATIENCE_S)
    if end is None:
        print("fake fluid: HELLO with the right token refused", file=sys.stderr)
        return 2

    step, before, first_dt = 0, 0.0, None
    for directory in Path.cwd().glob("[0-9]*"):
        index = directory / "uniform" / "time"
        if index.is_file():
            found = int(index.read_text().split("index")[1].split(";")[0])
            if found > step:
                step, before = found, float(directory.name)
    if step:
        print(f"fake fluid: resumed after step {step} t = {before!r}", flush=True)
    pending_write = None
    while True:
        step += 1
        message = end.receive([f"states-{step:08d}.bin", "stop-coupler.bin"])
        if pending_write is not None and message.kind is exchange.Kind.STATES:
            written, when, values = pending_write
            directory = Path.cwd() / repr(when) / "uniform"
            directory.mkdir(parents=True)
            (directory / "time").write_text(f"value {when!r};\nindex {written};\n")
            (directory.parent / "U").write_bytes(values)
            pending_write = None
        if message.kind is exchange.Kind.STOP:
            print(f"fake fluid: STOP received before step {step}", flush=True)
            return 0
        if message.kind is not exchange.Kind.STATES or message.step != step:
            print(f"fake fluid: expected STATES({step}), got {message.kind.name}({message.step})",
                  file=sys.stderr)
            return 5
        print(f"fake fluid: step {step} t = {message.time:.6e}", flush=True)
        if step == options.crash_at:
            print(f"fake fluid: floating point exception at step {step} (asked to crash)",
                  file=sys.stderr, flush=True)
            return 3
        if step == options.hang_at:
            while True:
                time.sleep(60)
        if options.garbage:
            end.send(f"forces-{step:08d}.bin", b"NOT A MESSAGE, just 48 bytes of garbage, padded!")
            time.sleep(PATIENCE_S)
            return 0
        time.sleep(options.compute_s)
        states = message.states
        forces = HydroForces(
            id=states.id,
            force=-options.drag * states.velocity,
            torque=-options.drag * states.angular_velocity,
            slip_rms=[step * 1e-6] * len(states),
        )
        if step == options.nan_at:
            forces.force[0, 2] = float("nan")
        dt, before = message.time - before, message.time
        first_dt = first_dt or dt
        forces.courant = options.courant * dt / first_dt
        end.send(f"forces-{step:08d}.bin", exchange.encode_forces(step, message.time, forces))
        if message.header.write:
            pending_write = (step, message.time, states.velocity.tobytes())
        if message.header.final:
            print("fake fluid: final step done", flush=True)
            end.close()
            return 0


if __name__ == "__main__":
    sys.exit(main())
