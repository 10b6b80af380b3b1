"""CasADi functions as compiled C, built once and cached on disk, called without CasADi.

A call of a CasADi ``Function`` from Python costs ~25 µs before any arithmetic (argument
conversion, the virtual machine, the result's ``DM``); the same function generated as C and
called through ``ctypes`` costs a few µs. :func:`compiled` generates the C source of a
function of one dense vector (CasADi's code generator) plus a C loop over stacked inputs,
compiles it with the machine's C compiler into a shared library kept under
``$XDG_CACHE_HOME/qt-retarget/codegen`` (default ``~/.cache/...``), named by a hash of the
function (its serialisation, or a caller's key: :func:`compiled_by_key`) and the compiler
flags, so a robot and term structure is compiled once per machine, and loads it.
:class:`CompiledFunction` then maps one NumPy vector (or a stack of them) to one NumPy vector
through pre-allocated buffers.

The compiler runs in the background: until the library is there (a first run on a fresh
machine) callers use the CasADi/NumPy path, which gives the same numbers, and :class:`Lazy`
switches over when it is done. Where there is no C compiler, or compiling fails, or
``RETARGET_CODEGEN=0``, :func:`compiled` returns None (warning once, one line, in the first
two cases): callers keep the CasADi/NumPy path.
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import shutil
import subprocess
import sys
import threading
import time
from pathlib import Path
from collections.abc import Callable
from typing import Any, NamedTuple

import numpy as np

#: compiler flags (part of the cache key). -Og: on the streaming linearisation (330 kB of
#: straight-line C) it compiled in 2.3 s and ran in 21 us a call; -O1 7.4 s and 23 us, -O2
#: 18 s and 22 us, -O0 1.9 s and 34 us (gcc 12, loaded 2-core machine).
CFLAGS: tuple[str, ...] = ("-Og", "-fPIC", "-shared", "-fno-math-errno")

#: flags for generated functions called many times per solve (``compiled(..., flags=...)``):
#: the closed-form distances of QTrobot's 32 pairs (65 kB of C) compiled in ~1 s and ran in
#: 1.8-2.7 us a call against -Og's 3.5; the streaming linearisation over a whole path (the
#: trajectory's warm start, one C loop) 5.5 us a frame against -Og's 7.3, compiled in ~11 s in
#: the background (gcc 12, loaded 2-core machine; the same bits in both); no FMA contraction
#: or other change of rounding
HOT_CFLAGS: tuple[str, ...] = ("-O2", "-fPIC", "-shared", "-fno-math-errno", "-ffp-contract=off")

#: appended to every generated source: the function over ``n`` stacked inputs in one call
#: (``x`` rows of ``n_in``, ``y`` rows of the output's ``nnz``), without Python per row
_BATCH_LOOP = """

CASADI_SYMBOL_EXPORT int NAME_batch(const casadi_real* x, casadi_real* y, long long n, long long n_in,
                                    long long nnz, const casadi_real** arg, casadi_real** res,
                                    casadi_int* iw, casadi_real* w) {
  long long i;
  for (i = 0; i < n; ++i) {
    arg[0] = x + i * n_in;
    res[0] = y + i * nnz;
    if (NAME(arg, res, iw, w, 0)) return 1;
  }
  return 0;
}
"""

#: bump when the generated code's interface changes (part of every cache key)
_VERSION = "1"
_LOADED: dict[str, "CompiledFunction"] = {}
#: per function (by id) or key: (function or None, digest(), build(), result): a library, None
#: (no compiler, failed) or a running build
_MEMO: dict[tuple[Any, ...], tuple[Any, ...]] = {}
_WARNED: set[str] = set()


class CEntry(NamedTuple):
    """What C code needs to call a generated function itself (see :meth:`CompiledFunction.c_entry`).

    ``address``: of CasADi's ``int f(const casadi_real** arg, casadi_real** res, casadi_int* iw,
    casadi_real* w, int mem)`` (``casadi_real`` double, ``casadi_int`` long long); ``n_arg``,
    ``n_res``, ``n_iw``, ``n_w``: the lengths of its work arrays (``f_work``, at least 1 each);
    ``n_in``, ``n_out``: the argument's and the result's rows; ``rows``: the result's structural
    non-zero rows (``res[0]`` receives ``len(rows)`` values).
    """

    address: int
    n_arg: int
    n_res: int
    n_iw: int
    n_w: int
    n_in: int
    n_out: int
    rows: np.ndarray


def enabled() -> bool:
    """False when the environment asks for the CasADi path (``RETARGET_CODEGEN=0``)."""
    return os.environ.get("RETARGET_CODEGEN", "1") not in ("0", "false", "no", "off")


def cache_dir() -> Path:
    """Where compiled libraries are kept: ``$XDG_CACHE_HOME/qt-retarget/codegen``."""
    root = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(root) / "qt-retarget" / "codegen"


def _compiler() -> str | None:
    return os.environ.get("CC") or shutil.which("cc") or shutil.which("gcc") or shutil.which("clang")


def _warn_once(what: str) -> None:
    if what not in _WARNED:
        _WARNED.add(what)
        print(f"note: {what}; the optimiser uses CasADi's interpreter (same results, slower)", file=sys.stderr)


class CompiledFunction:
    """A generated-C CasADi function ``x (n_in,) -> y (n_out,)``, dense, called through ctypes.

    The returned array is a fresh copy (callers keep slices of it between calls).
    """

    def __init__(self, library: Path, name: str) -> None:
        self.library = library
        lib = ctypes.CDLL(str(library))
        self._lib = lib  # keeps the library loaded
        n_in, _rows_in = _sparsity(lib, f"{name}_sparsity_in")
        n_out, out_rows = _sparsity(lib, f"{name}_sparsity_out")
        work = getattr(lib, f"{name}_work")
        work.argtypes = [ctypes.POINTER(ctypes.c_longlong)] * 4
        sizes = [ctypes.c_longlong(0) for _ in range(4)]
        work(*(ctypes.byref(s) for s in sizes))
        n_arg, n_res, n_iw, n_w = (max(int(s.value), 1) for s in sizes)
        self.n_in, self.n_out = n_in, n_out
        self._work_sizes = (n_arg, n_res, n_iw, n_w)
        self._x = np.zeros(n_in)
        self._nz = np.zeros(max(len(out_rows), 1))
        self._iw = np.zeros(n_iw, dtype=np.int64)
        self._w = np.zeros(n_w)
        dbl = ctypes.POINTER(ctypes.c_double)
        self._arg = (dbl * n_arg)(self._x.ctypes.data_as(dbl))
        self._res = (dbl * n_res)(self._nz.ctypes.data_as(dbl))
        fn = getattr(lib, name)
        fn.restype = ctypes.c_int
        fn.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_int]
        self._fn = fn
        self._call_args = (ctypes.addressof(self._arg), ctypes.addressof(self._res),
                           self._iw.ctypes.data, self._w.ctypes.data, 0)
        self._dense = len(out_rows) == n_out and bool(np.all(out_rows == np.arange(n_out)))
        self._rows = out_rows
        batch = getattr(lib, f"{name}_batch")
        batch.restype = ctypes.c_int
        batch.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_longlong, ctypes.c_longlong,
                          ctypes.c_longlong, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p]
        self._batch = batch
        self._arg_b = (dbl * n_arg)()
        self._res_b = (dbl * n_res)()
        self._lock = threading.Lock()

    def c_entry(self) -> CEntry:
        """The C function's address and work sizes, for C code that calls it in its own loops
        (with its own work arrays: the ones here serve :meth:`__call__` and :meth:`many`); valid
        while this object (which keeps the library loaded) lives."""
        address = ctypes.cast(self._fn, ctypes.c_void_p).value
        return CEntry(int(address or 0), *self._work_sizes, self.n_in, self.n_out, self._rows.copy())

    def many(self, X: np.ndarray) -> np.ndarray:
        """``(n, n_out)`` outputs of the rows of ``X (n, n_in)``, in one C loop."""
        X = np.ascontiguousarray(X, dtype=float)
        n, nnz = X.shape[0], len(self._rows)
        Y = np.empty((n, nnz))
        with self._lock:  # (the work arrays are shared; ctypes releases the GIL during the call)
            failed = n and self._batch(X.ctypes.data, Y.ctypes.data, n, self.n_in, nnz,
                                       ctypes.addressof(self._arg_b), ctypes.addressof(self._res_b),
                                       self._iw.ctypes.data, self._w.ctypes.data)
        if failed:
            raise RuntimeError(f"compiled function {self.library.name} failed")
        if self._dense:
            return Y
        out = np.zeros((n, self.n_out))
        out[:, self._rows] = Y
        return out

    def __call__(self, x: np.ndarray) -> np.ndarray:
        with self._lock:  # one caller at a time in the shared buffers (threads: the studio)
            self._x[:] = x
            if self._fn(*self._call_args):
                raise RuntimeError(f"compiled function {self.library.name} failed")
            if self._dense:
                return self._nz.copy()
            out = np.zeros(self.n_out)
            out[self._rows] = self._nz[: len(self._rows)]
            return out


class _Build:
    """A compiler running in the background for one library (see :func:`compiled`)."""

    def __init__(self, process: subprocess.Popen, library: Path, name: str,
                 loader: Callable[[Path, str], Any] | None = None) -> None:
        self.process, self.library, self.name = process, library, name
        self.loader = loader or _load
        self._next_poll = 0.0

    def result(self, wait: bool) -> "CompiledFunction | None | _Build":
        """The loaded library when the build is done, None if it failed, else itself."""
        if not wait:
            now = time.monotonic()
            if now < self._next_poll:  # polled at most every 50 ms: a one-frame call costs µs
                return self
            self._next_poll = now + 0.05
            if self.process.poll() is None:
                return self
        if self.process.wait() != 0 or not self.library.exists():
            _warn_once(f"compiling {self.name} failed")
            return None
        return self.loader(self.library, self.name)


def _sparsity(lib: Any, symbol: str) -> tuple[int, np.ndarray]:
    """Rows and structural non-zero rows of a generated function's column-vector argument 0:
    CasADi's compressed column format ``{nrow, ncol, colind…, row…}``, or ``{nrow, ncol, 1}``
    when dense."""
    fn = getattr(lib, symbol)
    fn.restype = ctypes.POINTER(ctypes.c_longlong)
    fn.argtypes = [ctypes.c_longlong]
    sp = fn(0)
    nrow, ncol = int(sp[0]), int(sp[1])
    if ncol != 1:
        raise ValueError(f"{symbol}: not a column vector")
    if int(sp[2]) == 1:  # dense
        return nrow, np.arange(nrow, dtype=np.int64)
    nnz = int(sp[3])
    return nrow, np.array([sp[4 + i] for i in range(nnz)], dtype=np.int64)


def compiled(function: Any, *, wait: bool = False, flags: tuple[str, ...] = CFLAGS) -> CompiledFunction | None:
    """``function`` (a CasADi ``Function`` of one dense column vector to one column vector)
    as compiled C, or None where that is not possible (see the module docstring).

    A library not in the cache yet is compiled in the background (a fresh machine's first
    run would otherwise wait ~2-8 s per function for the compiler): until it is there this
    returns None and callers use the CasADi/NumPy path, asking again on later calls (see
    :class:`Lazy`). With ``wait`` it blocks until the library is built. ``flags``: the
    compiler's (part of the cache key; :data:`CFLAGS` or :data:`HOT_CFLAGS`).
    """
    memo = ("function", id(function), flags)
    known = _MEMO.get(memo)
    if known is None or known[0] is not function:
        known = (function, lambda: _digest(function.serialize(), flags), lambda: function)
    return _resolve(memo, function.name(), known, wait, flags)


def compiled_by_key(name: str, key: str, build: Callable[[], Any], *, wait: bool = False,
                    flags: tuple[str, ...] = CFLAGS) -> CompiledFunction | None:
    """:func:`compiled` of the function ``build()`` returns, cached under ``key`` (a text
    that determines the function exactly, e.g. the numbers it is generated from): a cached
    library is then loaded without building the function or generating its source."""
    memo = ("key", name, key, flags)
    known = _MEMO.get(memo) or (None, lambda: _digest(key, flags), build)
    return _resolve(memo, name, known, wait, flags)


def _digest(text: str, flags: tuple[str, ...] = CFLAGS) -> str:
    return hashlib.sha256((f"{_VERSION}\0{' '.join(flags)}\0" + text).encode()).hexdigest()[:24]


def _resolve(memo: tuple[Any, ...], name: str, known: tuple[Any, ...], wait: bool,
             flags: tuple[str, ...] = CFLAGS) -> CompiledFunction | None:
    if not enabled():
        return None
    anchor, digest, build = known[:3]
    result = known[3] if len(known) > 3 else _start(name, digest(), build, flags)
    if isinstance(result, _Build):
        result = result.result(wait)
    if len(_MEMO) > 256:
        _MEMO.clear()
    _MEMO[memo] = (anchor, digest, build, result)  # (the function kept: its id stays its own)
    return None if isinstance(result, _Build) else result


class Lazy:
    """:func:`compiled` (or :func:`compiled_by_key`) asked again on each :meth:`get` until the
    library is built, then kept: callers built while the compiler runs switch over when done."""

    def __init__(self, function: Any = None, *, name: str = "", key: str = "",
                 build: Callable[[], Any] | None = None, flags: tuple[str, ...] = CFLAGS) -> None:
        self.function, self.name, self.key, self.build, self.flags = function, name, key, build, flags
        self._result: CompiledFunction | None = None
        self._final = not enabled()
        self._memo = ("function", id(function), flags) if function is not None else ("key", name, key, flags)

    def get(self, wait: bool = False) -> CompiledFunction | None:
        if self._final:
            return self._result
        if self.function is not None:
            result = compiled(self.function, wait=wait, flags=self.flags)
        else:
            result = compiled_by_key(self.name, self.key, self.build, wait=wait, flags=self.flags)
        entry = _MEMO.get(self._memo)
        if result is not None or entry is None or not isinstance(entry[3], _Build):
            self._result, self._final = result, True
        return result


def wait_all() -> None:
    """Wait for every background build of this process (tests, benchmarks)."""
    for memo, known in list(_MEMO.items()):
        if isinstance(known[3], _Build):
            _resolve(memo, known[3].name, known, True)
    for lib in list(_SOURCES):
        lib.get(wait=True)


def _load(library: Path, name: str) -> CompiledFunction:
    key = str(library)
    if key not in _LOADED:
        _LOADED[key] = CompiledFunction(library, name)
    return _LOADED[key]


def _start(name: str, digest: str, build: Callable[[], Any], flags: tuple[str, ...] = CFLAGS
           ) -> "CompiledFunction | None | _Build":
    """The loaded library if cached, else a :class:`_Build` compiling it, None without a compiler."""
    library = cache_dir() / f"{name}_{digest}.so"
    if library.exists():
        try:
            return _load(library, name)
        except (OSError, AttributeError, ValueError):
            library.unlink(missing_ok=True)  # a damaged or foreign file: build it again
    if _compiler() is None:
        _warn_once("no C compiler found")
        return None
    import casadi as ca

    function = build()
    if function.n_in() != 1 or function.n_out() != 1 or function.size2_in(0) != 1 or function.size2_out(0) != 1:
        raise ValueError("compiled() takes functions of one column vector to one column vector")
    generator = ca.CodeGenerator(f"{name}.c", {"with_header": False, "casadi_int": "long long int"})
    generator.add(function)
    return _compile(name, library, generator.dump() + _BATCH_LOOP.replace("NAME", name), flags, _load)


def _compile(name: str, library: Path, source: str, flags: tuple[str, ...],
             loader: Callable[[Path, str], Any]) -> "_Build | None":
    """Start the compiler on ``source`` in the background, into ``library``."""
    cc = _compiler()
    if cc is None:
        _warn_once("no C compiler found")
        return None
    folder = library.parent
    try:
        folder.mkdir(parents=True, exist_ok=True)
        stem = f"{library.stem}.{os.getpid()}"
        src, tmp = folder / f"{stem}.c", folder / f"{stem}.so.tmp"
        src.write_text(source)
        # compile, then move into place atomically (concurrent builders agree on the result);
        # the shell finishes the move even if this process exits first
        script = '"$0" "$@" && mv -f "$RT_TMP" "$RT_LIB"; status=$?; rm -f "$RT_SRC" "$RT_TMP"; exit $status'
        env = {**os.environ, "RT_TMP": str(tmp), "RT_LIB": str(library), "RT_SRC": str(src)}
        process = subprocess.Popen(["sh", "-c", script, cc, *flags, "-o", str(tmp), str(src), "-lm"], env=env,
                                   stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    except OSError as exc:
        _warn_once(f"compiling {name} failed ({str(exc).splitlines()[0][:80]})")
        return None
    return _Build(process, library, name, loader)


#: flags of hand-written sources (:class:`SourceLibrary`): small loops, compiled in well under a
#: second; -O3 -fno-trapping-math lets gcc vectorise the branchy ones (4x); nothing that changes
#: a rounding (no -ffast-math, no FMA contraction: results must equal the NumPy path's bit for bit)
SOURCE_CFLAGS: tuple[str, ...] = ("-O3", "-fPIC", "-shared", "-fno-math-errno", "-fno-trapping-math",
                                  "-ffp-contract=off")


def _load_cdll(library: Path, name: str) -> ctypes.CDLL:
    key = str(library)
    if key not in _LOADED:
        _LOADED[key] = ctypes.CDLL(key)  # type: ignore[assignment]
    return _LOADED[key]  # type: ignore[return-value]


class SourceLibrary:
    """A hand-written C source as a shared library (``ctypes.CDLL``), built like
    :func:`compiled`'s: once per machine, cached under a hash of the source and the flags,
    in the background; :meth:`get` is None until it is loaded, and None for good where
    there is no compiler, compiling failed or code generation is off (callers keep their
    NumPy path, which gives the same numbers)."""

    def __init__(self, name: str, source: str) -> None:
        self.name, self.source = name, source
        self._state: Any = None  # None: not started; _Build; CDLL; False: unavailable
        self._final = not enabled()

    def get(self, wait: bool = False) -> ctypes.CDLL | None:
        if self._final:
            return self._state or None
        if self._state is None:
            digest = hashlib.sha256(f"{_VERSION}\0{' '.join(SOURCE_CFLAGS)}\0{self.source}".encode()).hexdigest()[:24]
            library = cache_dir() / f"{self.name}_{digest}.so"
            state: Any = None
            if library.exists():
                try:
                    state = _load_cdll(library, self.name)
                except OSError:
                    library.unlink(missing_ok=True)
            if state is None:
                state = _compile(self.name, library, self.source, SOURCE_CFLAGS, _load_cdll)
            self._state = state if state is not None else False
            _SOURCES.append(self)
        if isinstance(self._state, _Build):
            result = self._state.result(wait)
            if isinstance(result, _Build):
                return None
            self._state = result if result is not None else False
        self._final = True
        return self._state or None


_SOURCES: list[SourceLibrary] = []
