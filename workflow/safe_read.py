"""Every file entrain reads from a user or a run directory, opened one way: judged before it is read.

A file handed in (a sphere source, a bed file, a run record, a checkpoint,
a case field) may be anything: a FIFO that blocks the first ``read``, a link
to ``/dev/zero`` that never ends, a symlink loop, a JSON document nested
200 000 deep, an HDF5 dataset declared with 10^11 rows and no data, a zip
member that inflates to gigabytes. Each reader here

- opens the path without blocking (``O_NONBLOCK``: a FIFO opens at once) and
  judges the *open descriptor* (``fstat``), so that what is read is what was
  judged: only a regular file goes on;
- bounds its size before reading (and reads at most that many bytes, in case
  the file grows meanwhile);
- parses with bounded depth (JSON) or checks the declared layout (HDF5
  datasets, ``.npz`` members) before any array is allocated from it.

A refusal is an :class:`UnreadableFile` (a ``SceneError``: exit 2 at the
command line) whose text is one line, ``KEY: got 'PATH', WHAT IS WRONG;
accepted: WHAT``, with no byte of the file's content in it. Standard library
and numpy only at import; h5py is imported where an HDF5 file is opened.
"""

from __future__ import annotations

import io
import itertools
import json
import math
import os
import stat
import zipfile
import zlib
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from typing import Any, BinaryIO

import numpy as np

from .errors import SceneError

__all__ = [
    "UnreadableFile",
    "JSON_DEPTH",
    "shown",
    "open_regular",
    "read_bytes",
    "read_text",
    "read_json",
    "json_depth",
    "open_hdf5",
    "h5_dataset",
    "h5_read",
    "MAX_CHUNKS_READ",
    "load_npz",
    "is_regular",
    "line_number",
]

JSON_DEPTH = 32
"""The deepest nesting of a JSON file entrain reads (its own are at most 4 deep)."""

_SHOWN = 120

MAX_CHUNKS_READ = 1 << 14
"""The most HDF5 chunks one :func:`h5_read` touches: entrain's particles.h5 needs at most 4 for a row
and one per 256 rows of ``time`` (each chunk judged costs about 16 us, HDF5's read of it 30)."""


class UnreadableFile(SceneError):
    """A file refused before (or while) it is read: one line naming the file and what is wrong."""


def shown(path: str | os.PathLike[str]) -> str:
    """The path as a message shows it: quoted (control characters escaped), cut when very long."""
    text = os.fspath(path)
    if len(text) <= _SHOWN:
        return repr(text)
    return f"{text[:_SHOWN]!r}... ({len(os.fsencode(text))} bytes)"


def _refuse(key: str, path: str | os.PathLike[str], problem: str, accepted: str) -> UnreadableFile:
    return UnreadableFile(f"{key}: got {shown(path)}, {problem}; accepted: {accepted}")


def _kind(mode: int) -> str:
    if stat.S_ISDIR(mode):
        return "a directory"
    if stat.S_ISFIFO(mode):
        return "a FIFO"
    if stat.S_ISCHR(mode):
        return "a character device"
    if stat.S_ISBLK(mode):
        return "a block device"
    if stat.S_ISSOCK(mode):
        return "a socket"
    return "not a regular file"


def _size_text(limit: int) -> str:
    for unit, shift in (("GiB", 30), ("MiB", 20), ("KiB", 10)):
        if limit >= 1 << shift and limit % (1 << shift) == 0:
            return f"{limit >> shift} {unit}"
    return f"{limit} bytes"


@contextmanager
def open_regular(path: str | os.PathLike[str], key: str, limit: int, what: str = "a file") -> Iterator[BinaryIO]:
    """``path`` opened for reading if it is a regular file of at most ``limit`` bytes.

    Opened with ``O_NONBLOCK`` and judged on the descriptor: a FIFO, a
    device, a directory, a socket, a dangling link or a link loop is refused
    in one line (``what`` says what was expected, e.g. ``"a sphere CSV
    file"``) without waiting and without reading.
    """
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | os.O_CLOEXEC)
    except OSError as error:
        reason = error.strerror or type(error).__name__
        raise _refuse(key, path, f"which cannot be opened ({reason})", f"{what}, readable") from None
    try:
        status = os.fstat(fd)
        if not stat.S_ISREG(status.st_mode):
            raise _refuse(key, path, f"which is {_kind(status.st_mode)}", f"{what}, a regular file")
        if status.st_size > limit:
            raise _refuse(key, path, f"a file of {status.st_size} bytes", f"{what} of at most {_size_text(limit)}")
        os.set_blocking(fd, True)
        handle = os.fdopen(fd, "rb")
    except BaseException:
        os.close(fd)
        raise
    with handle:
        yield handle


def read_bytes(path: str | os.PathLike[str], key: str, limit: int, what: str = "a file") -> bytes:
    """The bytes of a regular file of at most ``limit`` bytes (:func:`open_regular`)."""
    with open_regular(path, key, limit, what) as handle:
        # read(n) allocates n bytes before it reads: ask for the judged size (and one byte to
        # tell a file that grew), not for the limit
        size = os.fstat(handle.fileno()).st_size
        try:
            data = handle.read(size + 1)
        except OSError as error:
            raise _refuse(key, path, f"which cannot be read ({error.strerror or error})", f"{what}, readable") from None
    if len(data) > size:
        raise _refuse(key, path, "a file that grew while it was read", f"{what} of at most {_size_text(limit)}, unchanging")
    return data


_CONTROL = bytes(c for c in range(32) if c not in (9, 10, 13)) + b"\x7f"


def read_text(path: str | os.PathLike[str], key: str, limit: int, what: str = "a text file") -> str:
    """UTF-8 text (a byte-order mark dropped) without control characters but tab, LF and CR.

    Line ends are left as they are (``\\r\\n``, ``\\r``); :func:`str.splitlines`
    and the csv module read all three.
    """
    data = read_bytes(path, key, limit, what)
    for code in _CONTROL:
        at = data.find(bytes((code,)))
        if at >= 0:
            line = line_number(data, at)
            raise _refuse(key, path, f"which holds the control character 0x{code:02x} on line {line}",
                          f"{what}, UTF-8 text")
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as error:
        raise _refuse(key, path, f"which is not UTF-8 text (line {line_number(data, error.start)})",
                      f"{what}, UTF-8 text") from None


def line_number(data: bytes | str, at: int) -> int:
    """The line of character ``at`` of a text (bytes or str), lines ended by LF, CRLF or CR alike."""
    lf, cr, crlf = ("\n", "\r", "\r\n") if isinstance(data, str) else (b"\n", b"\r", b"\r\n")
    return data.count(lf, 0, at) + data.count(cr, 0, at) - data.count(crlf, 0, at) + 1


def json_depth(data: bytes) -> int:
    """The deepest nesting of ``[`` and ``{`` in a JSON text, strings skipped; O(bytes) in numpy."""
    raw = np.frombuffer(data, dtype=np.uint8)
    if not raw.size:
        return 0
    quote = raw == ord('"')
    backslash = raw == ord("\\")
    if backslash.any():
        # A quote is escaped when an odd run of backslashes stands right before it.
        runs = np.zeros(raw.size, dtype=np.int64)
        index = np.flatnonzero(backslash)
        # length of the backslash run ending at each position (vectorised run lengths)
        starts = np.ones(index.size, dtype=bool)
        starts[1:] = np.diff(index) != 1
        group = np.cumsum(starts) - 1
        first = index[starts][group]
        runs[index] = index - first + 1
        before = np.zeros(raw.size, dtype=np.int64)
        before[1:] = runs[:-1]
        quote &= (before % 2) == 0
    inside = (np.cumsum(quote) - quote) % 2 == 1  # after an odd number of quotes: in a string
    outside = ~inside & ~quote
    step = np.zeros(raw.size, dtype=np.int64)
    step[outside & ((raw == ord("[")) | (raw == ord("{")))] = 1
    step[outside & ((raw == ord("]")) | (raw == ord("}")))] = -1
    return int(np.cumsum(step).max(initial=0))


def read_json(
    path: str | os.PathLike[str], key: str, limit: int, what: str = "a JSON file", *,
    kind: type = dict, depth: int = JSON_DEPTH,
) -> Any:
    """A JSON file of at most ``limit`` bytes and ``depth`` levels whose top level is a ``kind``."""
    data = read_bytes(path, key, limit, what)
    found = json_depth(data)
    if found > depth:
        raise _refuse(key, path, f"JSON nested {found} deep", f"{what}, at most {depth} levels")
    try:
        value = json.loads(data.decode("utf-8"))
    except (UnicodeDecodeError, ValueError, RecursionError) as error:
        where = f" (line {error.lineno})" if isinstance(error, json.JSONDecodeError) else ""
        raise _refuse(key, path, f"which is not JSON{where}", what) from None
    if not isinstance(value, kind):
        names = {dict: "an object", list: "a list"}
        raise _refuse(key, path, f"JSON whose top level is {type(value).__name__}",
                      f"{what} ({names.get(kind, kind.__name__)} at the top level)")
    return value


@contextmanager
def open_hdf5(path: str | os.PathLike[str], key: str, limit: int, what: str = "an HDF5 file") -> Iterator[Any]:
    """An HDF5 file, read-only, opened through the descriptor :func:`open_regular` judged.

    A file HDF5 cannot open (truncated, not HDF5) is refused in one line.
    Read datasets through :func:`h5_dataset`, which judges each one's layout
    before a byte of it is read.
    """
    import h5py  # deferred: h5py

    with open_regular(path, key, limit, what) as handle:
        try:
            history = h5py.File(handle, "r")
        except (OSError, ValueError) as error:
            raise _refuse(key, path, f"which HDF5 cannot open ({_first_line(error)})", what) from None
        with history:
            yield history


def _first_line(error: BaseException) -> str:
    text = str(error).splitlines()[0] if str(error) else type(error).__name__
    return text[:80]


def h5_dataset(
    history: Any, name: str, key: str, path: str | os.PathLike[str], what: str, *,
    ndim: int | Sequence[int], dtype: str = "f", max_bytes: int, trailing: tuple[int, ...] = (),
) -> Any:
    """Dataset ``name`` of an open HDF5 file, its layout judged before it is read.

    It must be a dataset (not a group, a dangling or looping link), of
    ``ndim`` dimensions (one of them, if several), of a numeric kind in
    ``dtype`` (numpy kind letters: ``"f"`` float, ``"iu"`` integers, ``"b"``
    bool), whose trailing dimensions are ``trailing``, and whose declared
    size is at most ``max_bytes`` (a dataset declared with 10^11 rows and no
    data is refused here, before h5py allocates for it).
    """
    import h5py  # deferred: h5py

    parts = [part for part in name.split("/") if part]
    for depth in range(1, len(parts) + 1):
        # every link on the way a hard one: a soft link may loop, an external one names another
        # file (a FIFO: HDF5 would block opening it), and entrain writes neither
        step = "/".join(parts[:depth])
        try:
            link = history.get(step, getlink=True)
        except (KeyError, RuntimeError, OSError, ValueError, TypeError) as error:
            raise _refuse(key, path, f"whose {step} cannot be opened ({_first_line(error)})", what) from None
        if link is None:
            break
        if not isinstance(link, h5py.HardLink):
            kind = "an external" if isinstance(link, h5py.ExternalLink) else "a soft"
            raise _refuse(key, path, f"whose {step} cannot be opened ({kind} link)", f"{what} (hard links only)")
    try:
        found = history.get(name)
    except (KeyError, RuntimeError, OSError, ValueError) as error:
        raise _refuse(key, path, f"whose {name} cannot be opened ({_first_line(error)})", what) from None
    if not isinstance(found, h5py.Dataset):
        problem = "has no dataset " + name if found is None else f"whose {name} is not a dataset"
        raise _refuse(key, path, problem, what)
    if found.is_virtual or found.id.get_create_plist().get_external_count():
        # its data would come from other files, by name
        raise _refuse(key, path, f"whose {name} keeps its data in other files", f"{what} (data in the file itself)")
    dims = (ndim,) if isinstance(ndim, int) else tuple(ndim)
    shape = found.shape
    if shape is None or len(shape) not in dims or (trailing and tuple(shape[len(shape) - len(trailing):]) != trailing):
        raise _refuse(key, path, f"whose {name} has the shape {shape}", f"{what} ({name} of {_dims(dims, trailing)})")
    if found.dtype.kind not in dtype:
        raise _refuse(key, path, f"whose {name} is of type {found.dtype}", f"{what} ({name} numeric)")
    declared = int(np.prod(shape, dtype=object)) * found.dtype.itemsize
    if declared > max_bytes:
        raise _refuse(key, path, f"whose {name} declares {declared} bytes",
                      f"{what} ({name} of at most {_size_text(max_bytes)})")
    return found


_DEFLATE, _SHUFFLE, _FLETCHER32 = 1, 2, 3  # HDF5's filter ids; entrain writes gzip after shuffle
_FILTER_SLACK = 16  # bytes a chunk may inflate past its size (fletcher32 before deflate adds 4)


def h5_read(
    dataset: Any, key: str, path: str | os.PathLike[str], what: str, rows: int | slice = slice(None), *,
    max_bytes: int,
) -> np.ndarray:
    """``dataset[rows]`` (one index or a slice of the first axis) of a dataset from :func:`h5_dataset`.

    HDF5's gzip filter inflates a chunk for as long as its stream goes on,
    whatever the chunk's declared size: a file of kilobytes whose 48-byte
    chunk inflates to gigabytes. So before HDF5 reads, every stored chunk the
    selection touches is inflated here with the chunk's size as the bound,
    and the selection and the chunks it touches (at most ``MAX_CHUNKS_READ``,
    ``max_bytes`` inflated in all) are judged first. Filters other than
    gzip, shuffle and fletcher32 are refused.
    """
    shape = dataset.shape
    start, stop, _ = (slice(rows, rows + 1) if isinstance(rows, int) else rows).indices(shape[0] if shape else 0)
    itemsize = dataset.dtype.itemsize
    selected = max(stop - start, 0) * math.prod(shape[1:]) * itemsize
    if selected > max_bytes:
        raise _refuse(key, path, f"whose {dataset.name} would read {selected} bytes",
                      f"{what} (at most {_size_text(max_bytes)} read from {dataset.name})")
    if dataset.chunks is not None and stop > start:
        _judge_chunks(dataset, key, path, what, start, stop, max_bytes)
    try:
        return np.asarray(dataset[rows])
    except (OSError, ValueError, TypeError, RuntimeError) as error:
        raise _refuse(key, path, f"whose {dataset.name} cannot be read ({_first_line(error)})", what) from None


def _judge_chunks(dataset: Any, key: str, path: str | os.PathLike[str], what: str, start: int, stop: int,
                  max_bytes: int) -> None:
    plist = dataset.id.get_create_plist()
    filters = [plist.get_filter(i)[0] for i in range(plist.get_nfilters())]
    unknown = [code for code in filters if code not in (_DEFLATE, _SHUFFLE, _FLETCHER32)]
    if unknown:
        raise _refuse(key, path, f"whose {dataset.name} is compressed by HDF5 filter {unknown[0]}",
                      f"{what} (gzip, shuffle or fletcher32 only)")
    chunks, shape = dataset.chunks, dataset.shape
    spans = [range(start // chunks[0], (stop - 1) // chunks[0] + 1)]
    spans += [range(-(-extent // size)) for extent, size in zip(shape[1:], chunks[1:])]
    count = math.prod(len(span) for span in spans)
    chunk_bytes = math.prod(chunks) * dataset.dtype.itemsize
    if count > MAX_CHUNKS_READ or count * chunk_bytes > max_bytes:
        raise _refuse(key, path, f"whose {dataset.name} is cut in chunks of {chunks} ({count} to read)",
                      f"{what} (at most {MAX_CHUNKS_READ} chunks, {_size_text(max_bytes)} inflated, for one read)")
    if _DEFLATE not in filters:
        return
    skipped = 1 << filters.index(_DEFLATE)  # a chunk's filter mask bit: deflate not applied to it
    store = dataset.id
    for index in itertools.product(*spans):
        offset = tuple(i * size for i, size in zip(index, chunks))
        try:  # (get_chunk_info_by_coord would say whether it is stored, but walks every chunk per call)
            mask, raw = store.read_direct_chunk(offset)
        except (OSError, ValueError, RuntimeError):
            continue  # not stored (HDF5 gives the fill value), or unreadable (HDF5's own read then says so)
        if mask & skipped:
            continue
        inflater = zlib.decompressobj()
        try:
            inflated = len(inflater.decompress(raw, chunk_bytes + _FILTER_SLACK + 1))
        except zlib.error as error:
            raise _refuse(key, path, f"whose {dataset.name} has a chunk that is not gzip ({_first_line(error)})",
                          what) from None
        if inflated > chunk_bytes + _FILTER_SLACK or inflater.unconsumed_tail:
            raise _refuse(key, path, f"whose {dataset.name} has a chunk at {offset} that inflates past its "
                          f"{chunk_bytes} bytes", f"{what} (chunks that inflate to their declared size)")


def _dims(dims: tuple[int, ...], trailing: tuple[int, ...]) -> str:
    text = " or ".join(str(d) for d in dims) + " dimensions"
    return text + (f", the last {trailing}" if trailing else "")


def load_npz(
    path: str | os.PathLike[str], key: str, limit: int, names: Sequence[str], what: str = "an .npz file", *,
    max_bytes: int | None = None,
) -> dict[str, np.ndarray]:
    """The arrays ``names`` of an ``.npz`` file (no pickles), every member's inflated size judged first.

    ``max_bytes`` bounds the members' declared uncompressed sizes together
    (default: 16 times ``limit``); a truncated or non-zip file, a missing
    member or an object array is refused in one line.
    """
    data = read_bytes(path, key, limit, what)
    budget = 16 * limit if max_bytes is None else max_bytes
    try:
        with zipfile.ZipFile(io.BytesIO(data)) as archive:
            members = {info.filename: info for info in archive.infolist()}
            missing = [n for n in names if f"{n}.npy" not in members]
            if missing:
                raise _refuse(key, path, f"which has no array {missing[0]}", f"{what} with {', '.join(names)}")
            total = sum(members[f"{n}.npy"].file_size for n in names)
            if total > budget:
                raise _refuse(key, path, f"whose arrays inflate to {total} bytes",
                              f"{what} of at most {_size_text(budget)} of arrays")
            arrays = {}
            for name in names:
                with archive.open(f"{name}.npy") as member:
                    arrays[name] = np.lib.format.read_array(member, allow_pickle=False)
    except UnreadableFile:
        raise
    except (zipfile.BadZipFile, OSError, ValueError, EOFError, KeyError) as error:
        raise _refuse(key, path, f"which cannot be read as .npz ({_first_line(error)})", what) from None
    return arrays


def is_regular(path: str | os.PathLike[str]) -> bool:
    """Whether ``path`` is a regular file now (``lstat``-free: links followed; never blocks)."""
    try:
        return stat.S_ISREG(os.stat(path).st_mode)
    except (OSError, ValueError):
        return False

