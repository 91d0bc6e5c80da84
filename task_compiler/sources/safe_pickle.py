"""A restricted unpickler for user-supplied pickles (TCDM's ``s_0``, DAPG demonstrations).

A pickle can name any Python callable and run it while loading; this one resolves only numpy's
array-reconstruction globals and refuses everything else before it is called.
"""

from __future__ import annotations

import io
import pickle
import zipfile

#: The only globals a numpy-array pickle needs (numpy 1.x and 2.x module names); ``_codecs.encode``
#: (str -> bytes, no side effects) is how Python 3 writes an array's bytes at protocol 2.
ALLOWED_GLOBALS = frozenset({
    ("_codecs", "encode"),
    ("numpy.core.multiarray", "_reconstruct"), ("numpy._core.multiarray", "_reconstruct"),
    ("numpy", "ndarray"), ("numpy", "dtype"),
    ("numpy.core.multiarray", "scalar"), ("numpy._core.multiarray", "scalar"),
})  # fmt: skip


class NumpyOnlyUnpickler(pickle.Unpickler):
    """Unpickler that allows numpy's array reconstruction and plain containers, nothing else."""

    def find_class(self, module: str, name: str):
        if (module, name) in ALLOWED_GLOBALS:
            return super().find_class(module, name)
        raise pickle.UnpicklingError(f"refused global {module}.{name}")


def restricted_load(data: bytes):
    """Unpickle ``data`` allowing only numpy arrays (latin1 for Python-2 pickles such as DAPG's)."""
    return NumpyOnlyUnpickler(io.BytesIO(data), encoding="latin1").load()


def load_npy(raw: bytes):
    """One ``.npy`` member of an ``.npz``: plain arrays without pickle; an object array (a pickled
    dict, as in TCDM's ``s_0`` and every GRAB key) through ``restricted_load``, unwrapped when 0-d."""
    import numpy as np

    buf = io.BytesIO(raw)
    version = np.lib.format.read_magic(buf)
    header = np.lib.format.read_array_header_1_0 if version == (1, 0) else np.lib.format.read_array_header_2_0
    _shape, _fortran, dtype = header(buf)
    if dtype != np.dtype(object):
        buf.seek(0)
        return np.load(buf, allow_pickle=False)
    obj = restricted_load(buf.read())
    return obj.item() if isinstance(obj, np.ndarray) and obj.shape == () else obj


#: What reading a damaged archive raises (a truncated zip, a cut-off member, an unreadable file).
UNREADABLE = (zipfile.BadZipFile, EOFError, ValueError, OSError)


def load_npz(path, keys=None) -> dict:
    """The ``.npy`` members of an ``.npz`` (only ``keys`` where given, those present) through
    ``load_npy``: no pickle code runs. Raises one of ``UNREADABLE`` for a damaged file and
    ``pickle.UnpicklingError`` for a refused pickle; the caller words the message."""
    with zipfile.ZipFile(path) as z:
        members = {n[:-4]: n for n in z.namelist() if n.endswith(".npy")}
        wanted = members if keys is None else {k: members[k] for k in keys if k in members}
        out = {}
        for k, n in wanted.items():
            try:
                out[k] = load_npy(z.read(n))
            except pickle.UnpicklingError as e:  # say which member held the refused pickle
                raise pickle.UnpicklingError(f"member '{k}': {e}") from None
        return out


# ---------------------------------------------------------------- MANO model files


class _Stub:
    """What a chumpy array or a scipy sparse matrix in a MANO pickle becomes: its state, held."""

    def __setstate__(self, state):
        self.state = state if isinstance(state, dict) else {"x": state}


class _Chumpy(_Stub):
    pass


class _Sparse(_Stub):
    fmt = "csc"


class _SparseCSR(_Sparse):
    fmt = "csr"


def _reconstructor(cls, base, state):
    """copyreg's ``_reconstructor``, for the stubs alone (no other class is ever instantiated)."""
    if cls not in (_Chumpy, _Sparse, _SparseCSR) or base is not object or state is not None:
        raise pickle.UnpicklingError(f"refused reconstruction of {getattr(cls, '__name__', cls)!r}")
    return cls.__new__(cls)


_MANO_MAP = {
    **{("chumpy.ch", "Ch"): _Chumpy},
    **{(m, "csc_matrix"): _Sparse for m in ("scipy.sparse.csc", "scipy.sparse._csc")},
    **{(m, "csr_matrix"): _SparseCSR for m in ("scipy.sparse.csr", "scipy.sparse._csr")},
    ("copy_reg", "_reconstructor"): _reconstructor,
    ("copyreg", "_reconstructor"): _reconstructor,
    ("__builtin__", "object"): object,
    ("builtins", "object"): object,
}


class ManoUnpickler(NumpyOnlyUnpickler):
    """numpy arrays, plus what MANO's pickle holds: chumpy arrays and scipy sparse matrices,
    mapped to stubs (neither package's code runs); every other global is refused."""

    def find_class(self, module: str, name: str):
        if (module, name) in _MANO_MAP:
            return _MANO_MAP[(module, name)]
        return super().find_class(module, name)


def _plain(value):
    """A stub as numpy: a chumpy array's ``x``, a sparse matrix made dense from its arrays."""
    import numpy as np

    if isinstance(value, _Chumpy):
        x = value.state.get("x")
        if x is None:
            raise pickle.UnpicklingError("a chumpy array without its values ('x')")
        return np.asarray(x)
    if isinstance(value, _Sparse):
        import scipy.sparse

        s = value.state
        shape = tuple(int(n) for n in (s.get("_shape") or s.get("shape") or ()))
        if len(shape) != 2 or not all(k in s for k in ("data", "indices", "indptr")):
            raise pickle.UnpicklingError("a sparse matrix without its data, indices, indptr and shape")
        make = scipy.sparse.csc_matrix if value.fmt == "csc" else scipy.sparse.csr_matrix
        return make((np.asarray(s["data"]), np.asarray(s["indices"]), np.asarray(s["indptr"])), shape=shape).toarray()
    return value


def load_mano(data: bytes) -> dict:
    """A MANO model pickle (MANO_RIGHT.pkl) as a dict of numpy arrays and plain values, without
    running code from it; raises ``pickle.UnpicklingError`` naming a refused global."""
    obj = ManoUnpickler(io.BytesIO(data), encoding="latin1").load()
    if not isinstance(obj, dict):
        raise pickle.UnpicklingError(f"the file holds a {type(obj).__name__}, not MANO's dict")
    return {k: _plain(v) for k, v in obj.items()}
