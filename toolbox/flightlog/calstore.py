"""A calibration folder's per-step arrays, stored in chunks and read as far as a log needs.

A design's filter may hold arrays computed for every step of the calibration's length -
the augmented Kalman filter's gains, innovation covariances and whitening matrices, and
its signature banks (one entry every 2 s): for 10-minute calibration logs most of a
folder's size, and most of what detection on a short log spent reading. Such an array
(at least :data:`MIN_BYTES`; its first axis the filter's steps, or the design's signature
bank entries) leaves the design's pickle and is written, in its own exact bytes (``.npy``:
no code runs on loading), in chunks of :data:`CHUNK_STEPS` steps under ``arrays/``, each
with its SHA-256 in ``calibration.json``. Loading for one log reads, and checks, only the
chunks covering the log's steps (the entries of the banks before its end), so the filter
then holds exactly the first steps of the arrays it was calibrated with: the same numbers.
"""
from __future__ import annotations

import copy
import hashlib
import io
from pathlib import Path
from typing import Dict, List, Optional, Tuple

import numpy as np

from toolbox.errors import DataError

__all__ = ["CHUNK_STEPS", "MIN_BYTES", "ARRAYS_DIR", "split_design", "write_arrays",
           "restore_arrays"]

#: steps per chunk file
CHUNK_STEPS = 1000
#: arrays smaller than this stay in the design's pickle
MIN_BYTES = 1 << 20
ARRAYS_DIR = "arrays"


class _Stored:
    """The place of an array written beside the pickle (restored on loading)."""

    def __init__(self, name: str):
        self.name = name

    def __reduce__(self):
        return (_Stored, (self.name,))


def _owners(design):
    """``(prefix, object)`` holding per-step arrays: the design and its filter."""
    out = [("", design)]
    f = getattr(design, "filter", None)
    if f is not None and hasattr(f, "__dict__") and hasattr(f, "n_steps"):
        out.append(("filter.", f))
    return out


def split_design(design) -> Tuple[object, List[Tuple[str, str, np.ndarray]]]:
    """``(copy, arrays)``: a shallow copy of ``design`` (and of its filter) whose large
    per-step arrays are placeholders, and those arrays as ``(name, axis, array)``, axis
    ``"steps"`` (first axis the filter's steps) or ``"entries"`` (the signature banks').
    A design without a filter is returned as it is, with no arrays."""
    f = getattr(design, "filter", None)
    n_steps = getattr(f, "n_steps", None)
    if n_steps is None:
        return design, []
    bank = getattr(design, "signature_steps", None)
    n_entries = None if bank is None else len(bank)
    out = copy.copy(design)
    out.filter = copy.copy(f)
    arrays = []
    for prefix, obj in _owners(out):
        for attr, v in list(vars(obj).items()):
            if not (isinstance(v, np.ndarray) and v.ndim >= 1 and v.nbytes >= MIN_BYTES):
                continue
            if v.shape[0] == n_steps:
                axis = "steps"
            elif n_entries is not None and v.shape[0] == n_entries and v.ndim >= 3:
                axis = "entries"
            else:
                continue
            name = prefix + attr
            arrays.append((name, axis, v))
            setattr(obj, attr, _Stored(name))
    return out, arrays


def _chunks(axis: str, length: int, design) -> List[Tuple[int, int]]:
    if axis == "steps":
        return [(a, min(a + CHUNK_STEPS, length)) for a in range(0, length, CHUNK_STEPS)]
    group = np.asarray(design.signature_steps, int) // CHUNK_STEPS
    out, a = [], 0
    for b in range(1, length + 1):
        if b == length or group[b] != group[a]:
            out.append((a, b))
            a = b
    return out


def write_arrays(arrays, design, folder: Path, write_file) -> List[Dict[str, object]]:
    """Write ``arrays`` (from :func:`split_design` of ``design``) in chunks under
    ``folder/arrays``; the manifest for ``calibration.json``."""
    (folder / ARRAYS_DIR).mkdir()
    manifest = []
    for name, axis, arr in arrays:
        chunks = []
        for c, (a, b) in enumerate(_chunks(axis, arr.shape[0], design)):
            buf = io.BytesIO()
            np.save(buf, np.ascontiguousarray(arr[a:b]), allow_pickle=False)
            blob = buf.getvalue()
            rel = f"{ARRAYS_DIR}/{name}.{c:04d}.npy"
            write_file(str(folder / rel), lambda fh, blob=blob: fh.write(blob), binary=True)
            chunks.append({"file": rel, "start": int(a), "stop": int(b),
                           "sha256": hashlib.sha256(blob).hexdigest()})
        manifest.append({"name": name, "axis": axis, "shape": list(arr.shape),
                         "dtype": str(arr.dtype), "chunks": chunks})
    return manifest


def restore_arrays(design, manifest, folder: Path, steps: Optional[int] = None) -> Optional[int]:
    """Put the stored arrays back into ``design`` (unpickled), each read from its chunks
    and checked against its fingerprint: all of them, or with ``steps`` only the first
    ``steps`` steps (the filter then runs at most that many) and the bank entries that
    begin before them. The steps loaded (None: all)."""
    if not manifest:
        return None
    f = design.filter
    full = int(f.n_steps)
    n = full if steps is None else max(1, min(int(steps), full))
    bank = getattr(design, "signature_steps", None)
    n_entries = None
    if bank is not None:
        n_entries = max(1, int(np.searchsorted(np.asarray(bank), n, side="left")))
    for item in manifest:
        axis = item["axis"]
        want = n if axis == "steps" else int(n_entries if n_entries is not None
                                              else item["shape"][0])
        parts = []
        for ch in item["chunks"]:
            if ch["start"] >= want:
                break
            p = folder / ch["file"]
            blob = p.read_bytes() if p.is_file() else b""
            if hashlib.sha256(blob).hexdigest() != ch["sha256"]:
                raise DataError(f"calibration {folder}: {ch['file']} is missing or does not "
                                "match its fingerprint")
            parts.append(np.load(io.BytesIO(blob), allow_pickle=False))
        arr = np.concatenate(parts) if len(parts) > 1 else parts[0]
        arr = arr[:want]
        if list(arr.shape[1:]) != list(item["shape"][1:]) or str(arr.dtype) != item["dtype"]:
            raise DataError(f"calibration {folder}: {item['name']} has the wrong shape")
        owner, attr = (f, item["name"][7:]) if item["name"].startswith("filter.") else (
            design, item["name"])
        setattr(owner, attr, arr)
    for prefix, obj in _owners(design):
        left = [k for k, v in vars(obj).items() if isinstance(v, _Stored)]
        if left:
            raise DataError(f"calibration {folder}: {prefix}{left[0]} is not in its manifest")
    if n < full:
        f.n_steps = n
        if bank is not None:
            design.signature_steps = np.asarray(bank)[:n_entries]
            # tuples of per-entry arrays kept in the pickle (e.g. the matched tests'
            # templates): their first entries, as the banks'
            for attr, v in list(vars(design).items()):
                if (isinstance(v, tuple) and v and all(
                        isinstance(a, np.ndarray) and a.ndim >= 3 and a.shape[0] == len(bank)
                        for a in v)):
                    setattr(design, attr, tuple(a[:n_entries] for a in v))
        return n
    return None
