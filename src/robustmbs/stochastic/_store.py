"""Results store of a Monte Carlo run: a directory with one netCDF file per block of samples.

Layout: ``<store>/block-<start>-<stop>.nc`` (10-digit zero-padded sample indices, ``stop``
excluded) holds samples ``start .. stop - 1``:

- coordinate ``sample`` (the sample indices), variables ``status`` (int8, 0 = ok) and
  ``message`` (text, "" where ok), and one variable per output, dimensions ``("sample",
  ...)``, float64, NaN for failed samples: the output's declared dimension names (``dims`` of
  :func:`~robustmbs.stochastic.run_monte_carlo`, say ``("design", "component", "frequency")``)
  and its ``units`` attribute where declared, else ``"<name>_dim_0", ...`` (the fallback);
- attributes ``format`` (:data:`FORMAT`), ``seed`` (decimal text: seeds may exceed 64 bits),
  ``metadata`` (the study's hyperparameters as canonical JSON: keys sorted at every level),
  ``metadata_digest`` (``sha256:<hex>`` of that text: what the samples depend on, in one
  line) and ``checksum`` (``sha256:<hex>`` of the block's content, :func:`block_checksum`).

A block file is written to a hidden temporary name in the same directory, flushed to disk,
read back and verified against its checksum, and renamed into place (atomic on POSIX and
Windows), so that a file with the final name is complete when written: a killed run loses
only the blocks in flight. A file damaged later (a truncated copy, a flipped bit, garbage
bytes) no longer matches its checksum: :meth:`BlockStore.verify` says so, and the driver
recomputes the block instead of trusting it (after moving the damaged file aside as
``<name>.damaged``, which is no block file).

The files are netCDF-3 (64-bit offset), written by scipy through xarray: scipy is already
a dependency, while netCDF-4 through h5netcdf needs h5py, which h5netcdf no longer installs
by itself. netCDF-3 has no 64-bit integers, so sample indices are stored as int32 (runs of
fewer than 2**31 samples) and read back as int64.

The dimension names and units are labels: neither the checksum nor the metadata digest covers
them, so a store written before outputs could declare their dimensions (every block
``<name>_dim_k``) is read, verified and resumed as it was, and a resumed run's blocks may mix
both namings (:meth:`BlockStore.open_outputs` gives every block the declared names).
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import uuid
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from robustmbs._typing import FloatArray, IntArray
from robustmbs.errors import InputError

if TYPE_CHECKING:
    import xarray as xr

__all__ = [
    "FORMAT",
    "MAX_SAMPLES",
    "RESERVED_NAMES",
    "BlockStore",
    "DamagedBlockError",
    "StoredBlock",
    "block_checksum",
    "metadata_digest",
    "to_dataset",
]

#: Format tag written in every block file; bumped if the layout changes (2: checksums).
FORMAT = "robustmbs.montecarlo.block/2"
#: Most samples a stored run may hold (netCDF-3 stores the indices as int32).
MAX_SAMPLES = 2**31 - 1
#: Names an output may not take (they are the store's own variables).
RESERVED_NAMES = ("sample", "status", "message")

_ENGINE = "scipy"
_NC_FORMAT = "NETCDF3_64BIT"
_BLOCK_RE = re.compile(r"^block-(\d{10})-(\d{10})\.nc$")


def _range(path: Path) -> tuple[int, int]:
    m = _BLOCK_RE.match(path.name)
    if m is None:
        raise InputError(f"`path` must name a block file block-<start>-<stop>.nc, got {path}")
    return int(m.group(1)), int(m.group(2))


def _fsync_dir(path: Path) -> None:
    """Flush a directory's entries (a rename) to disk where the platform allows it."""
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def dims_of(name: str, ndim: int, declared: Mapping[str, tuple[str, ...]] | None = None) -> tuple[str, ...]:
    """Dimension names of output ``name`` with ``ndim`` trailing axes: ``("sample", *declared)``
    where ``declared`` names them, else the fallback ``("sample", "<name>_dim_0", ...)``."""
    if declared and name in declared:
        return ("sample", *declared[name])
    return ("sample", *(f"{name}_dim_{k}" for k in range(ndim)))


def is_fallback(name: str, dims: tuple[str, ...]) -> bool:
    """Whether ``dims`` (the trailing ones) are the fallback names of output ``name``."""
    return tuple(dims) == dims_of(name, len(dims))[1:]


def check_dims(dims: Any, units: Any) -> tuple[dict[str, tuple[str, ...]], dict[str, str]]:
    """Validate declared dimension names and units of outputs (InputError naming the entry).

    ``dims`` maps an output's name to the names of its trailing axes (identifiers, distinct,
    none of them ``"sample"``); ``units`` maps an output's name to a text.
    """
    out_d: dict[str, tuple[str, ...]] = {}
    out_u: dict[str, str] = {}
    if dims is not None:
        if not isinstance(dims, Mapping):
            raise InputError(f"`dims` must be a dict of output name to dimension names, got {type(dims).__name__}")
        for name, names in dims.items():
            t = (names,) if isinstance(names, str) else tuple(names) if isinstance(names, (list, tuple)) else None
            if (not isinstance(name, str) or t is None or not all(isinstance(d, str) and d.isidentifier() for d in t)
                    or "sample" in t or len(set(t)) != len(t)):
                raise InputError(f"`dims[{name!r}]` must be a sequence of distinct identifiers other than 'sample' "
                                 f"(the names of the output's axes after the sample axis), got {names!r}")
            out_d[name] = t
    if units is not None:
        if not isinstance(units, Mapping) or not all(isinstance(k, str) and isinstance(v, str)
                                                     for k, v in units.items()):
            raise InputError(f"`units` must be a dict of output name to a units text, got {units!r}")
        out_u = dict(units)
    return out_d, out_u


def to_dataset(indices: IntArray, outputs: Mapping[str, Any], dims: Mapping[str, tuple[str, ...]] | None = None,
               units: Mapping[str, str] | None = None) -> xr.Dataset:
    """Outputs as an xarray Dataset with a ``sample`` coordinate (the sample indices).

    ``outputs`` maps names to arrays of shape (n, ...), numpy or dask; ``dims`` the declared
    names of an output's trailing axes (the others get ``<name>_dim_k``), ``units`` their
    ``units`` attributes. Two outputs that share a dimension name must agree on its length.
    """
    import xarray as xr

    data = {name: (dims_of(name, np.ndim(a) - 1, dims), a, {} if not units or name not in units
                   else {"units": units[name]}) for name, a in outputs.items()}
    try:
        return xr.Dataset(data, coords={"sample": np.asarray(indices, dtype=np.int64)})
    except ValueError as err:
        raise InputError(f"the outputs' declared dimensions do not fit their shapes "
                         f"({ {k: (v[0], np.shape(v[1])) for k, v in data.items()} }): {err}") from None


def metadata_json(metadata: Mapping[str, Any] | None) -> str:
    """The study's hyperparameters as canonical JSON (keys sorted), or raise InputError."""
    if metadata is None:
        metadata = {}
    if not isinstance(metadata, Mapping):
        raise InputError(f"`metadata` must be a dict or None, got {type(metadata).__name__}")
    bad = [k for k in metadata if not isinstance(k, str)]
    if bad:
        raise InputError(f"`metadata` keys must be strings, got {bad!r}")
    try:
        return json.dumps(dict(metadata), sort_keys=True, default=_json_default)
    except (TypeError, ValueError) as exc:
        raise InputError(f"`metadata` must be JSON-serialisable, got {metadata!r}: {exc}") from None


def _json_default(value: Any) -> Any:
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, (Path, os.PathLike)):
        return os.fspath(value)
    raise TypeError(f"{type(value).__name__} {value!r} is not JSON-serialisable")


def metadata_digest(meta: str) -> str:
    """``sha256:<hex>`` of canonical metadata JSON text (:func:`metadata_json`)."""
    return "sha256:" + hashlib.sha256(meta.encode("utf-8")).hexdigest()


def metadata_differences(stored: str, given: str) -> list[str]:
    """Describe, setting by setting, how two canonical metadata JSON texts differ ([] if equal).

    Nested dictionaries are compared key by key and named by dotted paths
    (``'solver.band'``), so that a message names the setting that changed, not its section.
    """
    out: list[str] = []
    _diff(json.loads(stored), json.loads(given), "", out)
    return out


def _diff(a: Any, b: Any, path: str, out: list[str]) -> None:
    if isinstance(a, dict) and isinstance(b, dict):
        for key in sorted(set(a) | set(b)):
            sub = f"{path}.{key}" if path else key
            if key not in b:
                out.append(f"{sub!r} (only in the store: {a[key]!r})")
            elif key not in a:
                out.append(f"{sub!r} (not in the store, given {b[key]!r})")
            else:
                _diff(a[key], b[key], sub, out)
    elif a != b or (type(a) is not type(b) and not (_number(a) and _number(b))):
        out.append(f"{path!r} (store {a!r}, given {b!r})")


def _number(x: Any) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool)


class DamagedBlockError(InputError):
    """A block file that cannot be read or does not match its checksum."""


def block_checksum(
    indices: IntArray,
    status: np.ndarray,
    messages: tuple[str, ...],
    outputs: Mapping[str, FloatArray],
    seed: str,
    metadata: str,
) -> str:
    """``sha256:<hex>`` of a block's content, as stored and as read back.

    Hashed, in this order: the format tag, the seed and metadata texts, the sample indices
    (int64), the statuses (int8), the messages (UTF-8, each with its length), and the
    outputs by sorted name, each with its name, its shape and its float64 values
    (little-endian; every NaN as one canonical NaN, so that a NaN's payload bits, which no
    estimator reads, do not count as damage).
    """
    h = hashlib.sha256()

    def text(t: str) -> None:
        b = t.encode("utf-8")
        h.update(len(b).to_bytes(8, "little"))
        h.update(b)

    text(FORMAT)
    text(str(seed))
    text(metadata)
    h.update(np.ascontiguousarray(indices, dtype="<i8").tobytes())
    h.update(np.ascontiguousarray(status, dtype="i1").tobytes())
    h.update(len(messages).to_bytes(8, "little"))
    for m in messages:
        text(m)
    for name in sorted(outputs):
        a = np.asarray(outputs[name], dtype="<f8")
        a = np.where(np.isnan(a), np.nan, a).astype("<f8")
        text(name)
        h.update(repr(tuple(a.shape)).encode("ascii"))
        h.update(np.ascontiguousarray(a).tobytes())
    return "sha256:" + h.hexdigest()


@dataclass(frozen=True, eq=False)
class StoredBlock:
    """One block read back from the store.

    ``outputs`` holds the variables asked for (all by default), ``shapes`` the trailing
    shape of every output in the file (empty for a block whose evaluation raised).
    """

    start: int
    stop: int
    indices: IntArray
    status: np.ndarray
    messages: tuple[str, ...]
    outputs: dict[str, FloatArray]
    shapes: dict[str, tuple[int, ...]]
    seed: str
    metadata: str
    #: each output's trailing dimension names as written (the fallback in older files)
    dims: dict[str, tuple[str, ...]] = field(default_factory=dict)
    #: each output's ``units`` attribute, where it has one
    units: dict[str, str] = field(default_factory=dict)


class BlockStore:
    """A directory of block files (see the module's docstring for the layout).

    Parameters
    ----------
    path : str or os.PathLike
        The directory; created (with its parents) at the first write.
    """

    def __init__(self, path: str | os.PathLike[str]) -> None:
        try:
            self.path = Path(path)
        except TypeError:
            raise InputError(f"`store` must be a directory path, got {path!r}") from None
        if self.path.exists() and not self.path.is_dir():
            raise InputError(f"`store` must be a directory, got the file {str(self.path)!r}")

    def block_path(self, start: int, stop: int) -> Path:
        """The file of the block of samples ``start .. stop - 1``."""
        return self.path / f"block-{start:010d}-{stop:010d}.nc"

    def blocks(self) -> dict[tuple[int, int], Path]:
        """Every complete block file present, keyed by ``(start, stop)``, in index order."""
        if not self.path.is_dir():
            return {}
        found = {}
        for p in self.path.iterdir():
            m = _BLOCK_RE.match(p.name)
            if m:
                found[(int(m.group(1)), int(m.group(2)))] = p
        return dict(sorted(found.items()))

    def clear(self) -> list[str]:
        """Delete the store's own files (block files, ``*.damaged`` ones, a killed write's
        temporaries) and return the names of the other files, which are left alone."""
        if not self.path.is_dir():
            return []
        kept = []
        for p in self.path.iterdir():
            name = p.name
            own = (_BLOCK_RE.match(name) or (name.endswith(".nc.damaged") and _BLOCK_RE.match(name[:-8]))
                   or (name.startswith(".block-") and name.endswith(".tmp")))
            if own and (p.is_file() or p.is_symlink()):
                p.unlink()
            else:
                kept.append(name)
        return sorted(kept)

    def write(
        self,
        indices: IntArray,
        *,
        seed: int,
        metadata: str,
        status: np.ndarray,
        messages: tuple[str, ...],
        outputs: Mapping[str, FloatArray],
        dims: Mapping[str, tuple[str, ...]] | None = None,
        units: Mapping[str, str] | None = None,
    ) -> Path:
        """Write one block atomically and return its path.

        ``indices`` must be consecutive; ``metadata`` is canonical JSON text; ``dims`` and
        ``units`` the outputs' declared dimension names and units (:func:`to_dataset`). The
        file is read back and verified against its checksum before it takes its final name.
        """
        start, stop = int(indices[0]), int(indices[-1]) + 1
        if stop > MAX_SAMPLES:
            raise InputError(f"`n_samples` must be at most {MAX_SAMPLES} with a store, got {stop}")
        # netCDF-3 text loses trailing NULs: store (and hash) the messages as they read back
        messages = tuple(str(m).rstrip("\x00") for m in messages)
        status = np.asarray(status, dtype=np.int8)
        checksum = block_checksum(np.asarray(indices, dtype=np.int64), status, messages,
                                  outputs, str(seed), metadata)
        ds = to_dataset(indices.astype(np.int32), outputs, dims, units)
        ds["status"] = ("sample", status)
        ds["message"] = ("sample", np.array(messages, dtype=object))
        ds.attrs = {"format": FORMAT, "seed": str(seed), "metadata": metadata,
                    "metadata_digest": metadata_digest(metadata), "checksum": checksum}
        # No fill value: NaN stays the only mark of a missing output, read back as is.
        encoding: dict[str, dict[str, Any]] = {name: {"_FillValue": None} for name in outputs}
        self.path.mkdir(parents=True, exist_ok=True)
        final = self.block_path(start, stop)
        tmp = self.path / f".{final.name}.{os.getpid()}.{uuid.uuid4().hex}.tmp"
        try:
            ds.to_netcdf(tmp, engine=_ENGINE, format=_NC_FORMAT, encoding=encoding)
            with open(tmp, "rb+") as fh:
                os.fsync(fh.fileno())
            problem = self.verify(tmp, name=final.name)
            if problem is not None:
                # a write that does not read back is a fault of this machine (disk, memory):
                # stop rather than keep a block that the next resume would throw away
                raise OSError(f"block {final.name} did not read back as written: {problem}")
            os.replace(tmp, final)
            _fsync_dir(self.path)
        finally:
            tmp.unlink(missing_ok=True)
        return final

    @staticmethod
    def verify(path: Path, *, name: str | None = None) -> str | None:
        """None if the block file at ``path`` is intact, else what is wrong with it.

        Intact: it opens, has this :data:`FORMAT`, its sample indices are those its name
        (``name``, default the file's own) says, and its content matches its checksum.
        """
        try:
            BlockStore.read(path, name=name)
        except DamagedBlockError as exc:
            return str(exc)
        return None

    @staticmethod
    def quarantine(path: Path) -> Path:
        """Move a damaged block file aside as ``<name>.damaged`` (no longer a block file)."""
        target = path.with_name(path.name + ".damaged")
        os.replace(path, target)
        return target

    @staticmethod
    def read_header(path: Path) -> tuple[str, str, str]:
        """``(format, seed, metadata)`` attributes of a block file."""
        import xarray as xr

        with xr.open_dataset(path, engine=_ENGINE) as ds:
            attrs = dict(ds.attrs)
        return str(attrs.get("format", "")), str(attrs.get("seed", "")), str(attrs.get("metadata", "{}"))

    @staticmethod
    def read(path: Path, variables: Iterable[str] | None = None, *, name: str | None = None) -> StoredBlock:
        """Read a block file: status, messages, and the outputs named (None: all).

        Every output is read and the content checked against the block's checksum, so that
        nothing damaged is returned: :class:`DamagedBlockError` (an InputError) says what
        is wrong. ``name`` is the file name to take the block's range from (default the
        file's own; a temporary file being verified has another).
        """
        m = _BLOCK_RE.match(path.name if name is None else name)
        if m is None:
            raise InputError(f"`path` must name a block file block-<start>-<stop>.nc, got {path}")
        start, stop = int(m.group(1)), int(m.group(2))
        label = path.name if name is None else name
        import xarray as xr

        try:
            with xr.open_dataset(path, engine=_ENGINE) as ds:
                attrs = dict(ds.attrs)
                names = [v for v in ds.data_vars if v not in RESERVED_NAMES]
                indices = ds["sample"].values.astype(np.int64)
                status = ds["status"].values.astype(np.int8)
                messages = tuple(str(s) for s in ds["message"].values)
                values = {v: np.asarray(ds[v].values, dtype=np.float64) for v in names}
                dims = {v: tuple(str(d) for d in ds[v].dims[1:]) for v in names}
                units = {v: str(ds[v].attrs["units"]) for v in names if "units" in ds[v].attrs}
        except Exception as exc:  # any failure to parse is damage: the file is not trusted
            text = f"{type(exc).__name__}: {exc}".replace("\n", " ")[:300]
            raise DamagedBlockError(f"block file {label} cannot be read ({text})") from None
        fmt = str(attrs.get("format", ""))
        if fmt != FORMAT:
            raise DamagedBlockError(
                f"block file {label} has format {fmt!r}, not {FORMAT!r} (no checksum to verify it by)")
        if not np.array_equal(indices, np.arange(start, stop)):
            raise DamagedBlockError(f"block file {label} holds samples other than {start}..{stop - 1}")
        seed, meta = str(attrs.get("seed", "")), str(attrs.get("metadata", "{}"))
        expected = str(attrs.get("checksum", ""))
        got = block_checksum(indices, status, messages, values, seed, meta)
        if got != expected:
            raise DamagedBlockError(
                f"block file {label} does not match its checksum (stored {expected[:19]}..., "
                f"content {got[:19]}...): damaged after it was written")
        wanted = names if variables is None else [v for v in variables if v in names]
        return StoredBlock(
            start=start,
            stop=stop,
            indices=indices,
            status=status,
            messages=messages,
            outputs={v: values[v] for v in wanted},
            shapes={v: tuple(values[v].shape[1:]) for v in names},
            seed=seed,
            metadata=meta,
            dims=dims,
            units=units,
        )

    @staticmethod
    def open_outputs(
        paths: list[Path], shapes: Mapping[str, tuple[int, ...]], *, stops: list[int] | None = None,
        dims: Mapping[str, tuple[str, ...]] | None = None, units: Mapping[str, str] | None = None,
    ) -> xr.Dataset:
        """The outputs of several blocks, in the order given, as one lazy (dask) Dataset.

        A block without outputs (its evaluation raised) gets NaN of the ``shapes`` given.
        ``stops``: per block, the sample index to stop before (a block used in part, a
        resumed run shorter than the stored one); default the whole blocks. ``dims`` and
        ``units``: the outputs' names of their axes and units, given to every block whatever
        it was written with (a store of an older version, ``<name>_dim_k``, included).
        """
        if not paths:
            return to_dataset(np.zeros(0, dtype=np.int64), {})
        if not shapes:
            indices = np.concatenate([BlockStore.read(p, ()).indices for p in paths])
            if stops is not None:
                indices = np.concatenate(
                    [np.arange(_range(p)[0], stop, dtype=np.int64) for p, stop in zip(paths, stops, strict=True)])
            return to_dataset(indices, {})

        import xarray as xr

        def complete(ds: xr.Dataset) -> xr.Dataset:
            import dask.array as da

            n = ds.sizes["sample"]
            # each output rebuilt on the chosen names: a block's own names (declared, or the
            # fallback of an older file) are replaced position by position
            data = {}
            for name, shape in shapes.items():
                a = ds[name].data if name in ds else da.full((n, *shape), np.nan)
                attrs = {"units": units[name]} if units and name in units else {}
                data[name] = (dims_of(name, len(shape), dims), a, attrs)
            return xr.Dataset(data, coords={"sample": ds["sample"].values.astype(np.int64)})

        ds = xr.open_mfdataset(
            paths,
            engine=_ENGINE,
            combine="nested",
            concat_dim="sample",
            data_vars="all",
            coords="minimal",
            compat="override",
            join="exact",
            combine_attrs="drop",
            drop_variables=["status", "message"],
            preprocess=complete,
        )
        for name, u in (units or {}).items():  # the concatenation drops the variables' attributes
            if name in ds:
                ds[name].attrs["units"] = u
        if stops is not None and any(stop < _range(p)[1] for p, stop in zip(paths, stops, strict=True)):
            keep, offset = [], 0
            for p, stop in zip(paths, stops, strict=True):
                a, b = _range(p)
                keep.append(offset + np.arange(stop - a))
                offset += b - a
            ds = ds.isel(sample=np.concatenate(keep))
        return ds
