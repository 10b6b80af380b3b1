"""The certificate of straight joint-space segments as one compiled call.

The optimiser's collision checker (``segments_clearance``) certifies the segments between
consecutive configurations by breadth-first bisection with a motion bound: per level, every
open sub-segment is cut at its midpoint and the clearances there are computed. Near contact a
single segment needs ~2 levels, and the NumPy version then spends its time in per-call
overhead (a dozen small array operations and a compiled-function call per level), not
arithmetic. :class:`SegmentKernel` does the whole certification in C: the clearances of the
ends it is not given, the bounds of each (sub-)segment, the bisection, the midpoints'
clearances by calling the generated C of the closed-form distance function
(:mod:`solvers.codegen`, CasADi's ``int f(const double** arg, double** res, long long* iw,
double* w, int mem)``) through its address, and the worst value and where it was found.

Same semantics as the NumPy bisection, which stays the reference and the fallback (no
compiler, library not built yet, ``RETARGET_CODEGEN=0``): segments are independent, so the
C code runs each one's levels in turn, with the NumPy code's order of sub-segments in a
level (the lefts, then the rights), so ties resolve the same way. Only the motion bound's
sum over joints may round differently (NumPy's matrix product), and the midpoint distances
are the compiled function's (equal to the NumPy closed form to ~1e-12).
"""

from __future__ import annotations

import ctypes
import threading
from typing import Any, NamedTuple

import numpy as np

_SOURCE = r"""
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

typedef int (*distance_fn)(const double** arg, double** res, long long* iw, double* w, int mem);

/* NumPy's min: the first NaN wins (comparisons with NaN are false, so it then stays). */
static double row_min(const double* c, int64_t P) {
  double m = c[0];
  for (int64_t p = 1; p < P; ++p) if (c[p] < m || isnan(c[p])) m = c[p];
  return m;
}

typedef struct {
  double* q; double* c; double* t; double* low;  /* per node: (nq), (P), fraction, min of c */
  int64_t n, cap, nq, P;
} nodes_t;

static int grow(nodes_t* s, int64_t need) {
  if (need <= s->cap) return 0;
  int64_t cap = s->cap ? s->cap : 64;
  while (cap < need) cap *= 2;
  double* q = realloc(s->q, sizeof(double) * cap * s->nq); if (!q) return -1; s->q = q;
  double* c = realloc(s->c, sizeof(double) * cap * s->P); if (!c) return -1; s->c = c;
  double* t = realloc(s->t, sizeof(double) * cap); if (!t) return -1; s->t = t;
  double* l = realloc(s->low, sizeof(double) * cap); if (!l) return -1; s->low = l;
  s->cap = cap;
  return 0;
}

static int grow_index(int64_t** a, int64_t* cap, int64_t need) {
  if (need <= *cap) return 0;
  int64_t c = *cap ? *cap : 64;
  while (c < need) c *= 2;
  int64_t* p = realloc(*a, sizeof(int64_t) * c);
  if (!p) return -1;
  *a = p; *cap = c;
  return 0;
}

/* What certify_segments works on (see segment_kernel.SegmentKernel, which fills it once and
   sets K, tolerance and max_depth per call). */
typedef struct {
  void* function;          /* the generated distance function q (nq,) -> d (P,), m */
  const double** arg;      /* its work arrays (arg, res: at least 1 entry) */
  double** res;
  long long* iw;
  double* w;
  const double* levers;    /* (P, nq) per pair: how far its distance changes per rad of each joint */
  const double* margins;   /* (P,) */
  const int64_t* rows;     /* (nnz,) the function's structural output rows, NULL: dense */
  int64_t nnz, nq, P;
  const double* Q;         /* (K, nq) the segments' ends, rad */
  double* C;               /* (K, P) clearances at the rows of Q, m (rows with fill[r] computed here) */
  const int8_t* fill;      /* (K,) 1: compute row r of C */
  double* worst;           /* (K-1,) out: +inf if certified, else the (negative) clearance found */
  double* where;           /* (K-1,) out: the fraction where it was found (NaN if certified) */
  int64_t K;
  double tolerance;        /* m: sub-segments whose motion bound is below it are not opened */
  int64_t max_depth;       /* levels of midpoints at most */
} certify_t;

/* clearances (P,) at q: the function's distances less the margins; nonzero if it failed */
static int clearances_at(const certify_t* job, const double* q, double* d, double* nz, double* out) {
  job->arg[0] = q;
  job->res[0] = job->rows ? nz : d;
  if (((distance_fn)job->function)(job->arg, job->res, job->iw, job->w, 0)) return 1;
  if (job->rows) {
    for (int64_t p = 0; p < job->P; ++p) d[p] = 0.0;
    for (int64_t r = 0; r < job->nnz; ++r) d[job->rows[r]] = nz[r];
  }
  for (int64_t p = 0; p < job->P; ++p) out[p] = d[p] - job->margins[p];
  return 0;
}

/* Certify the K-1 segments Q[k] -> Q[k+1] (the NumPy bisection's semantics, one segment's
   levels after another). Returns the number of distance evaluations (filled rows and
   midpoints), -1 when out of memory, -2 when the function failed. */
int64_t certify_segments(const certify_t* job) {
  const int64_t K = job->K, nq = job->nq, P = job->P, nnz = job->nnz;
  const double *Q = job->Q, *levers = job->levers;
  double *C = job->C, *worst = job->worst, *where = job->where;
  const double tolerance = job->tolerance;
  const int64_t max_depth = job->max_depth;
  nodes_t s = {0};
  s.nq = nq; s.P = P;
  int64_t *ia = NULL, *ib = NULL, *na = NULL, *nb = NULL, *opened = NULL;
  int64_t cap_i = 0, cap_n = 0, cap_o = 0, cap_na = 0, cap_nb = 0;
  int64_t evaluations = 0, status = 0;
  double* dq = malloc(sizeof(double) * (nq > 0 ? nq : 1));
  double* d = malloc(sizeof(double) * (P > 0 ? P : 1));
  double* nz = malloc(sizeof(double) * (nnz > 0 ? nnz : 1));
  if (!dq || !d || !nz) { status = -1; goto done; }
  for (int64_t r = 0; r < K; ++r) {
    if (!job->fill[r]) continue;
    if (clearances_at(job, Q + r * nq, d, nz, C + r * P)) { status = -2; goto done; }
    ++evaluations;
  }
  for (int64_t k = 0; k + 1 < K; ++k) {
    worst[k] = INFINITY;
    where[k] = NAN;
    const double low_a = row_min(C + k * P, P), low_b = row_min(C + (k + 1) * P, P);
    if (low_a < 0.0 && low_a < worst[k]) { worst[k] = low_a; where[k] = 0.0; }
    if (low_b < 0.0 && low_b < worst[k]) { worst[k] = low_b; where[k] = 1.0; }
    if (!(low_a >= 0.0) || !(low_b >= 0.0)) continue;  /* an end collides (or is NaN): not opened */
    /* nodes 0 and 1: the segment's ends; one interval (0, 1) */
    s.n = 0;
    if (grow(&s, 2) || grow_index(&ia, &cap_i, 1) || grow_index(&ib, &cap_n, 1)) { status = -1; goto done; }
    for (int e = 0; e < 2; ++e) {
      memcpy(s.q + e * nq, Q + (k + e) * nq, sizeof(double) * nq);
      memcpy(s.c + e * P, C + (k + e) * P, sizeof(double) * P);
      s.t[e] = (double)e;
      s.low[e] = e ? low_b : low_a;
    }
    s.n = 2;
    ia[0] = 0; ib[0] = 1;
    int64_t n_int = 1;
    for (int64_t depth = 0; depth < max_depth && !(worst[k] < 0.0); ++depth) {
      /* which sub-segments open: ends clear and some pair's bound uncertain above tolerance */
      if (grow_index(&opened, &cap_o, n_int)) { status = -1; goto done; }
      int64_t n_open = 0;
      for (int64_t i = 0; i < n_int; ++i) {
        const int64_t a = ia[i], b = ib[i];
        if (!(s.low[a] >= 0.0) || !(s.low[b] >= 0.0)) continue;
        const double* qa = s.q + a * nq; const double* qb = s.q + b * nq;
        const double* ca = s.c + a * P; const double* cb = s.c + b * P;
        for (int64_t j = 0; j < nq; ++j) dq[j] = fabs(qb[j] - qa[j]);
        for (int64_t p = 0; p < P; ++p) {
          const double* L = levers + p * nq;
          double M = 0.0;
          for (int64_t j = 0; j < nq; ++j) M += dq[j] * L[j];
          if (0.5 * ((ca[p] + cb[p]) - M) < 0.0 && M >= tolerance) { opened[n_open++] = i; break; }
        }
      }
      if (!n_open) break;
      if (grow(&s, s.n + n_open) || grow_index(&na, &cap_na, 2 * n_open) || grow_index(&nb, &cap_nb, 2 * n_open)) {
        status = -1; goto done;
      }
      for (int64_t o = 0; o < n_open; ++o) {
        const int64_t i = opened[o], a = ia[i], b = ib[i], m = s.n++;
        const double* qa = s.q + a * nq; const double* qb = s.q + b * nq;
        double* qm = s.q + m * nq;
        for (int64_t j = 0; j < nq; ++j) qm[j] = 0.5 * (qa[j] + qb[j]);
        s.t[m] = 0.5 * (s.t[a] + s.t[b]);
        double* cm = s.c + m * P;
        if (clearances_at(job, qm, d, nz, cm)) { status = -2; goto done; }
        ++evaluations;
        const double low = row_min(cm, P);
        s.low[m] = low;
        if (low < 0.0 && low < worst[k]) { worst[k] = low; where[k] = s.t[m]; }
        na[o] = a; nb[o] = m;                    /* the left halves first, */
        na[n_open + o] = m; nb[n_open + o] = b;  /* then the right halves (the NumPy order) */
      }
      int64_t* x = ia; ia = na; na = x; x = ib; ib = nb; nb = x;
      int64_t y = cap_i; cap_i = cap_na; cap_na = y; y = cap_n; cap_n = cap_nb; cap_nb = y;
      n_int = 2 * n_open;
    }
  }
done:
  free(s.q); free(s.c); free(s.t); free(s.low);
  free(ia); free(ib); free(na); free(nb); free(opened); free(dq); free(d); free(nz);
  return status ? status : evaluations;
}
"""

#: the NumPy bisection's depth (levels of midpoints at most)
MAX_DEPTH = 40

_LIBRARY: Any = None
_dbl = ctypes.POINTER(ctypes.c_double)


class _Job(ctypes.Structure):
    """``certify_t`` of the C source (the same fields in the same order)."""

    _fields_ = [("function", ctypes.c_void_p), ("arg", ctypes.c_void_p), ("res", ctypes.c_void_p),
                ("iw", ctypes.c_void_p), ("w", ctypes.c_void_p), ("levers", ctypes.c_void_p),
                ("margins", ctypes.c_void_p), ("rows", ctypes.c_void_p), ("nnz", ctypes.c_int64),
                ("nq", ctypes.c_int64), ("P", ctypes.c_int64), ("Q", ctypes.c_void_p), ("C", ctypes.c_void_p),
                ("fill", ctypes.c_void_p), ("worst", ctypes.c_void_p), ("where", ctypes.c_void_p),
                ("K", ctypes.c_int64), ("tolerance", ctypes.c_double), ("max_depth", ctypes.c_int64)]


def _library() -> Any:
    """The loaded C library, or None (not built yet, no compiler, code generation off)."""
    global _LIBRARY
    if _LIBRARY is None:
        from solvers.codegen import SourceLibrary

        _LIBRARY = SourceLibrary("segment_kernel", _SOURCE)
    lib = _LIBRARY.get()
    if lib is not None and not getattr(lib, "_typed", False):
        lib.certify_segments.argtypes = [ctypes.c_void_p]
        lib.certify_segments.restype = ctypes.c_int64
        lib._typed = True
    return lib


def available() -> bool:
    """Whether the C library is loaded (without waiting for a build; starts one if needed)."""
    return _library() is not None


def wait_built() -> bool:
    """Block until the C library is built (tests, benchmarks); whether it is there."""
    _library()
    return _LIBRARY.get(wait=True) is not None


class Certificate(NamedTuple):
    """Segments between the rows of ``Q (K, nq)``.

    Attributes:
        worst: ``(K-1,)`` ``+inf`` where the segment is certified clear, else the (negative)
            clearance found (m).
        where: ``(K-1,)`` the fraction of the segment where it was found (NaN if certified).
        clearances: ``(K, P)`` the clearances at the rows of ``Q`` (m), the given ones and
            those computed here; None when none was computed here.
    """

    worst: np.ndarray
    where: np.ndarray
    clearances: np.ndarray | None


class SegmentKernel:
    """The certificate of joint-space segments by one C call, for one compiled distance function.

    Args:
        distances: a :class:`solvers.codegen.CompiledFunction` ``q (nq,) -> d (P,)`` (m): every
            pair's closed-form distance, exact for every pair (sphere/capsule pairs only).
        margins: ``(P,)`` each pair's margin (m): clearance = distance − margin.
        pair_levers: ``(P, nq)`` how far (m) the distance of each pair can change per radian of
            each joint (the sum of its two geometries' lever bounds).
    """

    def __init__(self, distances: Any, margins: np.ndarray, pair_levers: np.ndarray) -> None:
        entry = distances.c_entry()
        self.distances = distances  # keeps its library loaded
        self.margins = np.array(margins, dtype=float)
        self.pair_levers = np.array(pair_levers, dtype=float, order="C")
        self.P, self.nq = self.pair_levers.shape
        if self.P == 0 or entry.n_in != self.nq or entry.n_out != self.P or self.margins.shape != (self.P,):
            raise ValueError(f"distance function {entry.n_in} -> {entry.n_out} does not fit "
                             f"{self.P} pairs of {self.nq} joints")
        dense = len(entry.rows) == self.P and bool(np.all(entry.rows == np.arange(self.P)))
        self._rows = None if dense else np.ascontiguousarray(entry.rows, dtype=np.int64)
        self._arg = (_dbl * entry.n_arg)()
        self._res = (_dbl * entry.n_res)()
        self._iw = np.zeros(entry.n_iw, dtype=np.int64)
        self._w = np.zeros(entry.n_w)
        job = self._job = _Job()
        job.function, job.arg, job.res = entry.address, ctypes.addressof(self._arg), ctypes.addressof(self._res)
        job.iw, job.w = self._iw.ctypes.data, self._w.ctypes.data
        job.levers, job.margins = self.pair_levers.ctypes.data, self.margins.ctypes.data
        job.rows = None if self._rows is None else self._rows.ctypes.data
        job.nnz, job.nq, job.P = len(entry.rows), self.nq, self.P
        self._job_address = ctypes.addressof(job)
        self._capacity = 0
        self._grow(2)
        self._lock = threading.Lock()  # the buffers are shared; ctypes releases the GIL
        #: distance evaluations (rows filled and midpoints) of the last call
        self.evaluations = 0

    def _grow(self, K: int) -> None:
        """Buffers for ``K`` configurations (their addresses set in the job once, not per call:
        reading an array's address from Python costs more than copying two rows)."""
        if K <= self._capacity:
            return
        cap = max(2, 1 << (K - 1).bit_length())
        self._Q, self._C = np.zeros((cap, self.nq)), np.zeros((cap, self.P))
        self._fill = np.zeros(cap, dtype=np.int8)
        self._worst, self._where = np.zeros(cap), np.zeros(cap)
        job = self._job
        job.Q, job.C, job.fill = self._Q.ctypes.data, self._C.ctypes.data, self._fill.ctypes.data
        job.worst, job.where = self._worst.ctypes.data, self._where.ctypes.data
        self._capacity = cap

    def __call__(self, Q: np.ndarray, clearances: Any, tolerance_m: float,
                 max_depth: int = MAX_DEPTH) -> Certificate | None:
        """The :class:`Certificate` of the ``K − 1`` segments between the rows of ``Q (K, nq)``
        (rad), or None while the C library is not built (or there is none, or it ran out of
        memory): the caller's NumPy path decides.

        ``clearances``: ``(K, P)`` the clearances (m) at the rows of ``Q``, or a sequence of
        ``K`` rows ``(P,)`` where None marks a row to compute here (by the distance function).
        """
        lib = _library()
        if lib is None:
            return None
        K = len(Q)
        if K < 2 or np.shape(Q)[1:] != (self.nq,) or len(clearances) != K:
            raise ValueError(f"segments of {np.shape(Q)} with {len(clearances)} rows of clearances: "
                             f"expected (K >= 2, {self.nq}) and K rows")
        with self._lock:
            self._grow(K)
            self._Q[:K] = Q
            filled = False
            if isinstance(clearances, np.ndarray):
                self._C[:K] = clearances
                self._fill[:K] = 0
            else:
                for r, row in enumerate(clearances):
                    self._fill[r] = row is None
                    if row is None:
                        filled = True
                    else:
                        self._C[r] = row
            job = self._job
            job.K, job.tolerance, job.max_depth = K, float(tolerance_m), int(max_depth)
            status = lib.certify_segments(self._job_address)
            if status == -2:
                raise RuntimeError(f"compiled distance function {self.distances.library.name} failed")
            if status < 0:
                return None
            self.evaluations = int(status)
            return Certificate(self._worst[:K - 1].copy(), self._where[:K - 1].copy(),
                               self._C[:K].copy() if filled else None)
