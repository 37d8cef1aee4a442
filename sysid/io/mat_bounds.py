"""Checks of a MAT file's declared sizes and storage, made before anything is inflated.

* **MAT v5** (:func:`check_mat5`): every top-level variable's header is read from the bytes
  (tag, array flags, dimensions, name) and its size checked against the
  :class:`~sysid.io.limits.InflateLimit`: the byte count a compressed variable's inner header
  declares, what its dimensions need once read (numbers: elements x item size; cells and
  structs: one pointer per element), and the total of the file.  A zlib-compressed
  (``miCOMPRESSED``) variable is then inflated in pieces of at most 1 MiB with
  ``zlib.decompressobj().decompress(max_length=)`` (nothing kept) to prove that it inflates no
  further than its header declares, before :func:`scipy.io.loadmat` sees the file.
* **MAT v7.3 / HDF5** (:func:`check_hdf5`): the file's links are walked without following
  any (``Group.get(name, getlink=True)``); an external link, a dataset with external storage
  and a virtual dataset are refused, naming the dataset and where it points, so nothing
  outside the file is ever opened; every dataset's ``shape x itemsize`` is checked before it
  is read.
"""

from __future__ import annotations

import math
import struct
import zlib

from sysid.errors import LogFormatError
from sysid.io.limits import Budget
from sysid.io.messages import plain

__all__ = ["check_hdf5", "check_mat5", "dataset_bytes", "dataset_part"]

MI_INT8, MI_UINT32, MI_INT32, MI_MATRIX, MI_COMPRESSED = 1, 6, 5, 14, 15
#: Bytes per element of each numeric MATLAB class (mxDOUBLE_CLASS = 6 ... mxUINT64 = 15);
#: char arrays become 4-byte unicode; cells, structs and objects one pointer per element.
_ITEMSIZE = {4: 4, 6: 8, 7: 4, 8: 1, 9: 1, 10: 2, 11: 2, 12: 4, 13: 4, 14: 8, 15: 8,
             1: 8, 2: 8, 3: 8}
_SPARSE = 5
#: Inflate compressed variables in pieces of this many bytes.
PIECE = 1 << 20


class _Tags:
    """Element tags of a MAT v5 byte string in the file's byte order."""

    def __init__(self, order: str) -> None:
        self.u32x2 = struct.Struct(order + "II")
        self.order = order

    def tag(self, buf: bytes, pos: int) -> tuple[int, int, int, int]:
        """``(type, nbytes, data_start, next_element)`` of the element at ``pos``."""
        if pos + 8 > len(buf):
            raise ValueError("element tag cut short")
        first, second = self.u32x2.unpack_from(buf, pos)
        if first >> 16:  # small data element: type and size in 4 bytes, data in the next 4
            return first & 0xFFFF, first >> 16, pos + 4, pos + 8
        return first, second, pos + 8, pos + 8 + second + (-second % 8)


def _check_dims(budget: Budget, what: str, cls: int, dims: list[int], nzmax: int) -> None:
    if any(x < 0 for x in dims):
        raise LogFormatError(f"{budget.limit.path}: {what} has negative dimensions {dims}")
    if cls == _SPARSE:
        need = 16 * nzmax
    else:
        need = math.prod(dims) * _ITEMSIZE.get(cls, 8)
    budget.limit.check_part(f"{what} ({'x'.join(map(str, dims))})", need)
    budget.add_samples(what, math.prod(dims) if cls in _NUMERIC else 0)


_NUMERIC = (4, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15)
_CONTAINERS = (1, 2, 3)  # cell, struct, object: elements are nested matrices
_OPAQUE = (16, 17)  # function handles, MCOS objects: no dimensions, nested matrices
#: The MAT v5 data types (miINT8 ... miUTF32); 8, 10 and 11 are reserved.
_MI_TYPES = frozenset({1, 2, 3, 4, 5, 6, 7, 9, 12, 13, 14, 15, 16, 17, 18})
#: Deepest nesting of cells and structs walked.
MAX_DEPTH = 32


def _walk(tags: _Tags, buf: bytes, start: int, end: int, depth: int = 0
          ) -> tuple[int, list[int], str, int]:
    """Check the miMATRIX whose data is ``buf[start:end]``, nested matrices included.

    Every element's byte count must fit inside its matrix (a name or data element claiming
    more would make scipy allocate it); a cell's or struct's elements, at least 8 bytes
    each in the file, must fit too.  Returns class, dimensions, name and nzmax.
    """
    if depth > MAX_DEPTH:
        raise ValueError(f"cells nested deeper than {MAX_DEPTH}")
    pos, k = start, 0
    cls, dims, name, nzmax, nfields = 0, [0], "?", 0, 1
    while pos + 8 <= end:
        t, n, d, nxt = tags.tag(buf, pos)
        if d + n > end:
            raise ValueError(f"element at byte {pos} declares {n} bytes, {end - d} "
                             f"left in its variable")
        if t not in _MI_TYPES:
            # scipy reads a reserved type (8, 10, 11) out of bounds: a segmentation fault
            raise ValueError(f"element at byte {pos} has type {t}, not a MAT data type")
        if k == 0:
            if t != MI_UINT32 or n < 8:
                raise ValueError("array flags missing")
            flags, nzmax = tags.u32x2.unpack_from(buf, d)
            cls = flags & 0xFF
            if not 1 <= cls <= 17:
                raise ValueError(f"array class {cls}, not a MATLAB class (1 to 17)")
        elif k == 1 and cls not in _OPAQUE:
            if t != MI_INT32 or n % 4 or n == 0:
                raise ValueError("dimensions missing")
            dims = list(struct.unpack_from(f"{tags.order}{n // 4}i", buf, d))
            count = math.prod(max(x, 0) for x in dims)
            if cls in _CONTAINERS and 8 * count > end - start:
                raise ValueError(f"{'x'.join(map(str, dims))} elements declared in "
                                 f"{end - start} bytes")
        elif k == 2 and t == MI_INT8:
            name = buf[d:d + n].decode("latin-1")
        elif cls == 2 and k == 3 and t == MI_INT32 and n == 4:
            (flen,) = struct.unpack_from(f"{tags.order}i", buf, d)
            nfields = max(flen, 1)
        elif t == MI_MATRIX and n:
            _walk(tags, buf, d, d + n, depth + 1)
        pos, k = nxt, k + 1
    if cls == 2 and 8 * math.prod(max(x, 0) for x in dims) > (end - start) * nfields:
        raise ValueError(f"struct of {'x'.join(map(str, dims))} elements declared in "
                         f"{end - start} bytes")
    return cls, dims, name, nzmax


def _peek(tags: _Tags, head: bytes) -> tuple[int, list[int], str, int]:
    """Class, dimensions, name, nzmax of the matrix at the start of ``head`` (its first
    bytes, the rest unchecked); (0, [0], '?', 0) where unreadable."""
    cls, dims, name, nzmax = 0, [0], "?", 0
    try:
        t, n, d, pos = tags.tag(head, 8)
        if t == MI_UINT32 and n >= 8:
            flags, nzmax = tags.u32x2.unpack_from(head, d)
            cls = flags & 0xFF
        t, n, d, pos = tags.tag(head, pos)
        if t == MI_INT32 and n and not n % 4 and d + n <= len(head):
            dims = list(struct.unpack_from(f"{tags.order}{n // 4}i", head, d))
        t, n, d, _ = tags.tag(head, pos)
        if t == MI_INT8 and d + n <= len(head):
            name = head[d:d + n].decode("latin-1")
    except (ValueError, struct.error):
        pass
    return cls, dims, name, nzmax


def _refuse(budget: Budget, where: str, exc: ValueError) -> LogFormatError:
    return LogFormatError(f"{budget.limit.path}: variable at {where}: malformed header "
                          f"({exc})")


#: Compressed variables up to this size are kept while inflating and walked whole.
WALK_MAX_BYTES = 64 << 20


def _inflate_compressed(budget: Budget, data: bytes, tags: _Tags, where: str) -> None:
    """Check one miCOMPRESSED element: its inner header, then that it inflates no further."""
    lim = budget.limit
    dec = zlib.decompressobj()
    try:
        head = dec.decompress(data, 4096)
        t, n, _d, _ = tags.tag(head, 0)
    except (ValueError, zlib.error):
        raise LogFormatError(f"{lim.path}: variable at {where} (zlib) does not inflate to a "
                             f"variable header") from None
    if t != MI_MATRIX:
        raise LogFormatError(f"{lim.path}: variable at {where} (zlib) holds element type {t}; "
                             f"expected a matrix ({MI_MATRIX})")
    declared = n + 8
    budget.add_bytes(f"variable {plain(_peek(tags, head)[2])} at {where} (zlib)", declared)
    keep = declared <= WALK_MAX_BYTES
    pieces = [head]
    got = len(head)
    try:
        while got <= declared and not dec.eof:
            piece = dec.decompress(dec.unconsumed_tail, PIECE)
            if not piece:
                break
            got += len(piece)
            if keep or len(pieces) < 2:
                pieces.append(piece)
    except zlib.error as exc:
        raise LogFormatError(f"{lim.path}: variable at {where} (zlib) does not inflate "
                             f"({exc})") from None
    if got > declared:
        raise LogFormatError(f"{lim.path}: variable {plain(_peek(tags, head)[2])} at "
                             f"{where} (zlib) inflates past the {declared} bytes its header "
                             f"declares; refused")
    if not dec.eof:
        raise LogFormatError(f"{lim.path}: variable at {where} (zlib) ends after {got} of the "
                             f"{declared} bytes its header declares")
    body = b"".join(pieces)
    try:
        cls, dims, name, nzmax = _walk(tags, body, 8, min(declared, len(body)))
    except (ValueError, struct.error) as exc:
        if keep:
            raise _refuse(budget, where, exc) from None
        # only its first piece kept: its header, the rest bounded by the declared size
        cls, dims, name, nzmax = _peek(tags, head)
    _check_dims(budget, f"variable {plain(name)} at {where}", cls, dims, nzmax)


def check_mat5(path: str, budget: Budget) -> None:
    """Check every top-level variable of a MAT v5 file against ``budget`` (see module doc).

    Raises
    ------
    LogFormatError
        A variable that declares, needs or inflates to more than the limit, one whose
        compressed data inflates past its own header, or one whose elements declare more
        bytes than their variable holds.
    """
    with open(path, "rb") as f:
        buf = f.read()
    if len(buf) < 128 or buf[126:128] not in (b"IM", b"MI"):
        return  # MAT v4 (uncompressed: bounded by the file itself) or not MAT: scipy decides
    tags = _Tags("<" if buf[126:128] == b"IM" else ">")
    pos = 128
    while pos + 8 <= len(buf):
        try:
            t, n, d, nxt = tags.tag(buf, pos)
        except (ValueError, struct.error):
            return
        where = f"byte {pos}"
        if d + n > len(buf):
            raise LogFormatError(f"{path}: variable at {where}: {n} bytes declared, "
                                 f"{len(buf) - d} left in the file")
        if t == MI_COMPRESSED:
            _inflate_compressed(budget, buf[d:d + n], tags, where)
            nxt = d + n  # compressed elements are not padded
        elif t == MI_MATRIX:
            budget.add_bytes(f"variable at {where}", n)
            try:
                cls, dims, name, nzmax = _walk(tags, buf, d, d + n)
            except (ValueError, struct.error) as exc:
                raise _refuse(budget, where, exc) from None
            _check_dims(budget, f"variable {plain(name)} at {where}", cls, dims, nzmax)
        pos = nxt


def _where_to(ds) -> str:
    """Where an HDF5 dataset's data lives outside the file, or '' when it is inside."""
    try:
        external = ds.external
    except Exception:  # noqa: BLE001 - h5py raises several; then ask the low level
        external = None
    if external:
        return "external storage in " + ", ".join(plain(str(e[0]), 400) for e in external)
    if getattr(ds, "is_virtual", False):
        try:
            srcs = {plain(v.file_name, 400) for v in ds.virtual_sources()}
        except Exception:  # noqa: BLE001
            srcs = {"(unreadable mapping)"}
        return "a virtual dataset mapping " + ", ".join(sorted(srcs))
    return ""


def check_hdf5(f, budget: Budget) -> None:
    """Walk an open ``h5py.File`` without following links; refuse what points outside it.

    Raises
    ------
    LogFormatError
        An external link, a dataset with external storage or a virtual dataset (naming the
        dataset and where it points), one that needs a filter plugin; a dataset whose
        ``shape x itemsize`` is over the per-part limit (the file's total counts what is
        read, see :mod:`sysid.io.matlab`).
    """
    import h5py

    path = budget.limit.path
    seen: set = set()
    todo = [("", f)]
    while todo:
        prefix, group = todo.pop()
        for name in list(group.keys()):
            full = f"{prefix}/{name}"
            link = group.get(name, getlink=True)
            if isinstance(link, h5py.ExternalLink):
                raise LogFormatError(f"{path}: {plain(full, 80)} is an external link to "
                                     f"{plain(link.filename, 400)}:{plain(link.path, 200)}; "
                                     f"refused (nothing outside the file is read)")
            if isinstance(link, h5py.SoftLink):
                continue  # points inside the file: its target is walked as a hard link
            obj = group.get(name)
            key = hash(obj.id)
            if key in seen:
                continue
            seen.add(key)
            if isinstance(obj, h5py.Group):
                todo.append((full, obj))
            elif isinstance(obj, h5py.Dataset):
                _check_dataset(budget, full, obj)


#: HDF5 filters built into the library (deflate, shuffle, fletcher32, szip, nbit,
#: scaleoffset) and h5py's lzf: anything else would load a plugin from outside the file.
_FILTERS = {1, 2, 3, 4, 5, 6, 32000}


def _check_dataset(budget: Budget, full: str, ds) -> None:
    where = _where_to(ds)
    if where:
        raise LogFormatError(f"{budget.limit.path}: dataset {plain(full, 80)} has {where}; "
                             f"refused (nothing outside the file is read)")
    dcpl = ds.id.get_create_plist()
    for i in range(dcpl.get_nfilters()):
        fid = dcpl.get_filter(i)[0]
        if fid not in _FILTERS:
            raise LogFormatError(f"{budget.limit.path}: dataset {plain(full, 80)} needs HDF5 "
                                 f"filter {fid}, a plugin from outside the file; refused")
    budget.limit.check_part(dataset_part(full, ds), dataset_bytes(ds))


def dataset_part(full: str, ds) -> str:
    """How a dataset is named in a refusal: path and shape."""
    return f"dataset {plain(full, 80)} ({'x'.join(map(str, ds.shape or ())) or 'scalar'})"


def dataset_bytes(ds) -> int:
    """Bytes a dataset takes once read: elements x item size."""
    return math.prod(ds.shape or ()) * ds.dtype.itemsize
