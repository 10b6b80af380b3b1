"""Sequential passes over a chain of stages as compiled C loops (with NumPy references).

Two recursions that run in time order and so cannot be one NumPy expression over the
stages, where a Python loop pays ~10-20 µs of interpreter per stage:

* :func:`bounded_viterbi`: the min-plus dynamic programme over ``S`` independent chains of
  ``N`` stages with ``P`` states each, transition costs chosen per stage from a few
  ``(P, P)`` tables (forbidden transitions ``inf``), and the backtrack of the best path;
* :func:`clamp_steps`: ``out[k] = clip(x[k], out[k-1] − b[k], out[k-1] + b[k])``.

The C source is compiled once per machine (:class:`solvers.codegen.SourceLibrary`, in the
background); until then, or without a compiler, the NumPy references below run instead.
Both give the same numbers bit for bit for NaN-free input: the C code does the same IEEE
operations in the same order (the Viterbi skips only candidates that are ``+inf`` either
way; the tests compare them on random input, ties and ``inf`` included). The C code is
vectorised where that keeps each element's operations: the grid scores across cells, the
Viterbi stage across the rows of a transition table (along its diagonals), both also built for
AVX2 where gcc can (chosen at load time by the CPU; no FMA, so the same roundings).
"""

from __future__ import annotations

import ctypes
import math
import threading
from typing import Any

import numpy as np

_SOURCE = r"""
#include <math.h>
#include <stdint.h>
#include <stdlib.h>

/* The grid-scoring loops also in an AVX2 build, chosen at load time where the CPU has it (gcc's
   function multi-versioning, ELF ifuncs): twice the lanes of the baseline's SSE2, the same IEEE
   operations (AVX2 brings no FMA, and contraction is off), so the same bits. */
#if defined(__GNUC__) && !defined(__clang__) && defined(__x86_64__) && defined(__linux__)
#define WIDE_SIMD __attribute__((target_clones("avx2", "default")))
#else
#define WIDE_SIMD
#endif
/* Helpers of a WIDE_SIMD function are inlined into each of its builds (a static helper compiled
   once would be the baseline's code in both). */
#if defined(__GNUC__)
#define INLINED static inline __attribute__((always_inline))
#else
#define INLINED static inline
#endif

/* Whether none of x[0..n) is NaN or -inf (then no candidate table + total is NaN). */
static int no_nan_or_neginf_f(const float* x, int64_t n) {
  int bad = 0;
  for (int64_t i = 0; i < n; ++i) bad |= (x[i] != x[i]) | (x[i] == -INFINITY);
  return !bad;
}

static int no_nan_or_neginf_d(const double* x, int64_t n) {
  int bad = 0;
  for (int64_t i = 0; i < n; ++i) bad |= (x[i] != x[i]) | (x[i] == -INFINITY);
  return !bad;
}

/* The scan of every row of one stage, candidate by candidate (any input; a NaN wins). */
static void stage_rows(const double* T, const int64_t* bd, const float* tot, const float* c, int64_t* b, float* out,
                       int64_t P) {
  for (int64_t to = 0; to < P; ++to) {
    const double* row = T + to * P;
    const int64_t lo = bd[2 * to], hi = bd[2 * to + 1];
    double best = INFINITY;
    int64_t arg = 0;
    if (lo <= hi) {
      best = row[lo] + (double)tot[lo];
      arg = lo;
      if (!isnan(best)) {
        for (int64_t from = lo + 1; from <= hi; ++from) {
          double v = row[from] + (double)tot[from];
          if (v < best) { best = v; arg = from; }
          else if (isnan(v)) { best = v; arg = from; break; }
        }
      }
      if (best == INFINITY) arg = 0;
    }
    b[to] = arg;
    out[to] = (float)(best + (double)c[to]);
  }
}

/* The same stage along the table's diagonals (from = to + d), all rows at once per offset d:
   vectorised across rows. Each row still meets its candidates in increasing `from` and keeps
   the first strict minimum; without NaN candidates (the caller checked) that is stage_rows'
   result: a row none of whose candidates is finite keeps best = inf, arg = 0. diag (nd, P):
   diag[j][to] = T[to][to + dmin + j]. best, arg (P) work. */
INLINED void stage_diagonals(const double* diag, int64_t dmin, int64_t nd, const float* tot, const float* c,
                            int64_t* b, float* out, int64_t P, double* restrict best, int64_t* restrict arg) {
  for (int64_t to = 0; to < P; ++to) { best[to] = INFINITY; arg[to] = 0; }
  for (int64_t j = 0; j < nd; ++j) {
    const int64_t d = dmin + j;
    const int64_t first = d < 0 ? -d : 0, last = d > 0 ? P - d : P;
    const double* restrict D = diag + j * P;
    const float* restrict from_total = tot + d;
    for (int64_t to = first; to < last; ++to) {
      const double v = D[to] + (double)from_total[to];
      const double bt = best[to];
      const int64_t lower = -(int64_t)(v < bt);  /* all bits where v wins (a mask gcc vectorises) */
      best[to] = v < bt ? v : bt;
      arg[to] = (arg[to] & ~lower) | ((to + d) & lower);
    }
  }
  for (int64_t to = 0; to < P; ++to) {
    b[to] = arg[to];
    out[to] = (float)(best[to] + (double)c[to]);
  }
}

/* Min-plus Viterbi (see chain_kernels.bounded_viterbi). cost (S, N, P) float32; total
   (S, P) float32 in: stage 0's totals, out: the last stage's; tables (K, P, P) double laid
   out (to, from); which (S, N) int64: the table of each stage (entry 0 unused); back (N, S, P)
   int64 work; path (S, N) int64 out. Candidates are double (table + total), the argmin the
   first minimum (a NaN wins, as NumPy's), the new total float32 of (best + cost). */
WIDE_SIMD int bounded_viterbi(const float* cost, float* total, const double* tables, const int64_t* which,
                              int64_t* back, int64_t* path, int64_t S, int64_t N, int64_t P, float* scratch,
                              const int64_t* band, int64_t K, int64_t by_rows) {
  /* band (K, P, 2): per table row the first and last finite entry (first > last: none). Only
     those are scanned: an entry outside is +inf, a candidate inf + total (total > -inf, not
     NaN) = inf, which never beats a finite one and, when every candidate is inf, the full
     scan's first minimum is index 0: the same result as scanning the whole row. Without NaN
     or -inf anywhere (no candidate can be NaN) the rows are scanned along the diagonals
     inside the bands (stage_diagonals), else (or with by_rows: the tests) one by one
     (stage_rows). */
  double* diag = NULL;
  int64_t* dmin = NULL;
  int64_t* nd = NULL;
  int64_t* at = NULL;
  double* best = NULL;
  int64_t* arg = NULL;
  if (!by_rows && N > 1 && P > 0 && no_nan_or_neginf_f(cost, S * N * P) && no_nan_or_neginf_f(total, S * P)
      && no_nan_or_neginf_d(tables, K * P * P)) {
    dmin = malloc(sizeof(int64_t) * K);
    nd = malloc(sizeof(int64_t) * K);
    at = malloc(sizeof(int64_t) * K);
    best = malloc(sizeof(double) * P);
    arg = malloc(sizeof(int64_t) * P);
    int64_t size = 0;
    if (dmin && nd && at && best && arg) {
      for (int64_t t = 0; t < K; ++t) {  /* the offsets d = from - to inside any row's band */
        const int64_t* bd = band + t * P * 2;
        int64_t lo = P, hi = -P;
        for (int64_t to = 0; to < P; ++to) {
          if (bd[2 * to] > bd[2 * to + 1]) continue;
          if (bd[2 * to] - to < lo) lo = bd[2 * to] - to;
          if (bd[2 * to + 1] - to > hi) hi = bd[2 * to + 1] - to;
        }
        dmin[t] = lo;
        nd[t] = hi >= lo ? hi - lo + 1 : 0;
        at[t] = size;
        size += nd[t] * P;
      }
      diag = malloc(sizeof(double) * (size > 0 ? size : 1));
    }
    if (diag) {
      for (int64_t t = 0; t < K; ++t) {
        const double* T = tables + t * P * P;
        for (int64_t j = 0; j < nd[t]; ++j) {
          const int64_t d = dmin[t] + j;
          for (int64_t to = 0; to < P; ++to)
            diag[at[t] + j * P + to] = (to + d >= 0 && to + d < P) ? T[to * P + to + d] : INFINITY;
        }
      }
    }
  }
  for (int64_t k = 1; k < N; ++k) {
    for (int64_t s = 0; s < S; ++s) {
      const int64_t t = which[s * N + k];
      const float* tot = total + s * P;
      const float* c = cost + (s * N + k) * P;
      int64_t* b = back + (k * S + s) * P;
      float* out = scratch + s * P;
      if (diag)
        stage_diagonals(diag + at[t], dmin[t], nd[t], tot, c, b, out, P, best, arg);
      else
        stage_rows(tables + t * P * P, band + t * P * 2, tot, c, b, out, P);
    }
    for (int64_t i = 0; i < S * P; ++i) total[i] = scratch[i];
  }
  free(diag); free(dmin); free(nd); free(at); free(best); free(arg);
  for (int64_t s = 0; s < S; ++s) {
    const float* tot = total + s * P;
    int64_t arg = 0;
    float best = tot[0];
    if (!isnan(best)) {
      for (int64_t j = 1; j < P; ++j) {
        if (tot[j] < best) { best = tot[j]; arg = j; }
        else if (isnan(tot[j])) { arg = j; break; }
      }
    }
    path[s * N + N - 1] = arg;
    for (int64_t k = N - 1; k > 0; --k) path[s * N + k - 1] = back[(k * S + s) * P + path[s * N + k]];
  }
  return 0;
}

/* One cell's direction cost against one frame's targets (u0..u2, f0..f2, weight wi): the cell's
   upper-arm direction U0..U2 and forearm terms (Fa: A, Fb: B, Fc: C0 coefficients). float32
   throughout, each operation rounded as NumPy's element-wise float32 ufuncs round it
   (chain_kernels.sinusoid_scores). The one definition of a cell's score: every kernel below
   scores through it. */
INLINED float cell_score(float u0, float u1, float u2, float f0, float f1, float f2, float wi,
                         float U0, float U1, float U2, float Fa0, float Fa1, float Fa2, float Fb0, float Fb1,
                         float Fb2, float Fc0, float Fc1, float Fc2, float cl, float sl, float ch, float sh) {
  float a = f0 * Fa0;
  a += f1 * Fa1;
  a += f2 * Fa2;
  float b = f0 * Fb0;
  b += f1 * Fb1;
  b += f2 * Fb2;
  float c0 = f0 * Fc0;
  c0 += f1 * Fc1;
  c0 += f2 * Fc2;
  float lo_end = a * cl; lo_end += b * sl;
  float hi_end = a * ch; hi_end += b * sh;
  float end = lo_end >= hi_end ? lo_end : hi_end;
  const float in_lo = cl * b, in_lo2 = sl * a, in_hi = sh * a, in_hi2 = ch * b;
  float aa = a * a;
  float bb = b * b;
  aa += bb;
  const float peak = sqrtf(aa);
  end = (in_lo >= in_lo2 && in_hi >= in_hi2) ? peak : end;  /* the peak inside the limits */
  float cost = u0 * U0;
  cost += u1 * U1;
  cost += u2 * U2;
  cost += c0;
  cost += end;
  return wi - cost;
}

/* Cells [c_begin, c_end) of a grid (U (3, C), F (3, 3C): A | B | C0 blocks) against one frame's
   targets t (tu | tf | w, 7 floats) into o[0 .. c_end - c_begin). */
INLINED void score_cells(const float* t, const float* restrict U, const float* restrict F, int64_t C,
                         int64_t c_begin, int64_t c_end, float cl, float sl, float ch, float sh, float* restrict o) {
  for (int64_t c = c_begin; c < c_end; ++c)
    o[c - c_begin] = cell_score(t[0], t[1], t[2], t[3], t[4], t[5], t[6], U[c], U[C + c], U[2 * C + c], F[c],
                                F[3 * C + c], F[6 * C + c], F[C + c], F[4 * C + c], F[7 * C + c], F[2 * C + c],
                                F[5 * C + c], F[8 * C + c], cl, sl, ch, sh);
}

/* Every cell against two frames' targets t1, t2 into o1, o2: each cell's vectors loaded once
   for both (measured ~18% faster than two passes; the same numbers). */
INLINED void score_cells_pair(const float* t1, const float* t2, const float* restrict U, const float* restrict F,
                              int64_t C, float cl, float sl, float ch, float sh, float* restrict o1,
                              float* restrict o2) {
  for (int64_t c = 0; c < C; ++c) {
    const float U0 = U[c], U1 = U[C + c], U2 = U[2 * C + c];
    const float Fa0 = F[c], Fa1 = F[3 * C + c], Fa2 = F[6 * C + c], Fb0 = F[C + c], Fb1 = F[4 * C + c];
    const float Fb2 = F[7 * C + c], Fc0 = F[2 * C + c], Fc1 = F[5 * C + c], Fc2 = F[8 * C + c];
    o1[c] = cell_score(t1[0], t1[1], t1[2], t1[3], t1[4], t1[5], t1[6], U0, U1, U2, Fa0, Fa1, Fa2, Fb0, Fb1, Fb2,
                       Fc0, Fc1, Fc2, cl, sl, ch, sh);
    o2[c] = cell_score(t2[0], t2[1], t2[2], t2[3], t2[4], t2[5], t2[6], U0, U1, U2, Fa0, Fa1, Fa2, Fb0, Fb1, Fb2,
                       Fc0, Fc1, Fc2, cl, sl, ch, sh);
  }
}

/* Frame i's targets (tu | tf | w) as score_cells takes them. */
INLINED void frame_targets(const float* tu, const float* tf, const float* w, int64_t i, float* t) {
  t[0] = tu[3 * i]; t[1] = tu[3 * i + 1]; t[2] = tu[3 * i + 2];
  t[3] = tf[3 * i]; t[4] = tf[3 * i + 1]; t[5] = tf[3 * i + 2];
  t[6] = w[i];
}

/* Direction cost of every (frame, cell) of the arm seed's grid (chain_kernels.sinusoid_scores). */
WIDE_SIMD int sinusoid_scores(const float* restrict tu, const float* restrict tf, const float* restrict w,
                    const float* restrict U, const float* restrict F, float cl, float sl, float ch, float sh,
                    float* restrict out, int64_t n, int64_t C) {
  float t[7];
  for (int64_t i = 0; i < n; ++i) {
    frame_targets(tu, tf, w, i, t);
    score_cells(t, U, F, C, 0, C, cl, sl, ch, sh, out + i * C);
  }
  return 0;
}

/* NumPy's argmin of x[0..n) (the first NaN, else the first minimum). */
static int64_t argmin_f(const float* x, int64_t n) {
  int64_t arg = 0;
  float best = x[0];
  if (isnan(best)) return 0;
  for (int64_t j = 1; j < n; ++j) {
    if (x[j] < best) { best = x[j]; arg = j; }
    else if (isnan(x[j])) return j;
  }
  return arg;
}

/* NumPy's min of x[0..n) (a NaN wins; otherwise the first of equal minima). */
static float min_f(const float* x, int64_t n) {
  float m = x[0];
  for (int64_t j = 1; j < n; ++j) {
    const float v = x[j];
    if (v < m || isnan(v)) m = v;
    if (isnan(m)) break;
  }
  return m;
}

/* sinusoid_reduced's reductions of one frame's roll-major scores: m (P) the row minima,
   *best the best cell (pitch-major index). */
INLINED void reduce_frame(const float* restrict scratch, int64_t P, int64_t R, float* restrict m, int64_t* best) {
  for (int64_t p = 0; p < P; ++p) m[p] = scratch[p];
  for (int64_t r = 1; r < R; ++r) {  /* min_f along each row: a NaN wins, else the first minimum */
    const float* restrict x = scratch + r * P;
    for (int64_t p = 0; p < P; ++p) {
      const float v = x[p], cur = m[p];
      m[p] = ((v < cur) | ((v != v) & (cur == cur))) ? v : cur;
    }
  }
  const int64_t p = argmin_f(m, P);
  int64_t arg = 0;  /* argmin_f of row p (stride P) */
  float b = scratch[p];
  if (!isnan(b)) {
    for (int64_t r = 1; r < R; ++r) {
      const float v = scratch[r * P + p];
      if (v < b) { b = v; arg = r; }
      else if (isnan(v)) { arg = r; break; }
    }
  }
  *best = p * R + arg;
}

/* What the seed's passes need of a (P, R) grid's scores per frame, without keeping them
   (chain_kernels.sinusoid_reduced): rowmin (n, P) each pitch row's best score (NumPy's min over
   the roll axis) and best (n,) the frame's best cell (NumPy's first argmin over the pitch-major
   cells: the first minimum of the first best row). Ut, Ft: the grid's U, F with the cells in
   roll-major order (cell r * P + p), so that the minimum over the roll axis runs along
   contiguous pitch rows (vectorised; the cells' scores are the same wherever they are stored).
   The frames are scored two at a time (score_cells_pair). scratch (2*P*R) float32 work. */
WIDE_SIMD int sinusoid_reduced(const float* restrict tu, const float* restrict tf, const float* restrict w,
                     const float* restrict Ut, const float* restrict Ft, float cl, float sl, float ch, float sh,
                     int64_t n, int64_t P, int64_t R, float* restrict scratch, float* restrict rowmin,
                     int64_t* restrict best) {
  const int64_t C = P * R;
  float t1[7], t2[7];
  int64_t i = 0;
  for (; i + 1 < n; i += 2) {
    frame_targets(tu, tf, w, i, t1);
    frame_targets(tu, tf, w, i + 1, t2);
    score_cells_pair(t1, t2, Ut, Ft, C, cl, sl, ch, sh, scratch, scratch + C);
    reduce_frame(scratch, P, R, rowmin + i * P, best + i);
    reduce_frame(scratch + C, P, R, rowmin + (i + 1) * P, best + i + 1);
  }
  if (i < n) {
    frame_targets(tu, tf, w, i, t1);
    score_cells(t1, Ut, Ft, C, 0, C, cl, sl, ch, sh, scratch);
    reduce_frame(scratch, P, R, rowmin + i * P, best + i);
  }
  return 0;
}

/* The scores of one pitch row per frame (chain_kernels.sinusoid_row_scores): out (n, R) the
   cells rows[i] * R .. rows[i] * R + R - 1 of frame i, as sinusoid_scores scores them. */
WIDE_SIMD int sinusoid_row_scores(const float* restrict tu, const float* restrict tf, const float* restrict w,
                        const float* restrict U, const float* restrict F, float cl, float sl, float ch, float sh,
                        int64_t n, int64_t P, int64_t R, const int64_t* restrict rows, float* restrict out) {
  const int64_t C = P * R;
  float t[7];
  for (int64_t i = 0; i < n; ++i) {
    frame_targets(tu, tf, w, i, t);
    score_cells(t, U, F, C, rows[i] * R, rows[i] * R + R, cl, sl, ch, sh, out + i * R);
  }
  return 0;
}

/* One frame of the arm seed's cell choice (chain_kernels.sinusoid_frame_cells): the scores of
   sinusoid_scores, the global best cell, and the continuity passes of one frame: the best pitch
   row of the per-row minima plus the entry cost from the previous pitch, then the best column
   of that row plus the entry cost from the previous roll (tables (P, P) / (R, R), symmetric). */
static int64_t nearest(const double* axis, int64_t n, double x) {
  int64_t arg = 0;
  double best = fabs(axis[0] - x);
  for (int64_t j = 1; j < n; ++j) {
    double d = fabs(axis[j] - x);
    if (d < best) { best = d; arg = j; }
  }
  return arg;
}

static int64_t entry_argmin(float* total, int64_t n, const double* trans, const double* absd, int64_t start,
                            double bound) {
  if (start >= 0) {
    for (int64_t j = 0; j < n; ++j) {
      double add = trans[start * n + j] + (absd[start * n + j] > bound ? INFINITY : 0.0);
      total[j] = (float)((double)total[j] + add);
    }
  }
  return argmin_f(total, n);
}

WIDE_SIMD int sinusoid_frame_cells(const float* tu, const float* tf, const float* w, const float* U, const float* F,
                         float cl, float sl, float ch, float sh, int64_t P, int64_t R,
                         const double* pitch, const double* roll, const double* prev, int64_t has_prev, double bound,
                         const double* trans_p, const double* absd_p, const double* trans_r, const double* absd_r,
                         float* scores, float* work, int64_t* cells) {
  const int64_t C = P * R;
  sinusoid_scores(tu, tf, w, U, F, cl, sl, ch, sh, scores, 1, C);
  cells[0] = argmin_f(scores, C);
  for (int64_t p = 0; p < P; ++p) work[p] = min_f(scores + p * R, R);  /* per pitch row its best roll's score */
  const int64_t p = entry_argmin(work, P, trans_p, absd_p, has_prev ? nearest(pitch, P, prev[0]) : -1, bound);
  for (int64_t r = 0; r < R; ++r) work[r] = scores[p * R + r];
  const int64_t r = entry_argmin(work, R, trans_r, absd_r, has_prev ? nearest(roll, R, prev[1]) : -1, bound);
  cells[1] = p;
  cells[2] = r;
  return 0;
}

/* out[k] = clip(x[k], out[k-1] - b[k], out[k-1] + b[k]) per column (x, out (N, M) double,
   b (N,) double); with has_prev, out[-1] = prev (M,), else out[0] = x[0]. As np.clip:
   max(lo) first, then min(hi). moved (N,) int8: any column changed. */
int clamp_steps(const double* x, const double* b, const double* prev, int64_t has_prev, double* out,
                int8_t* moved, int64_t N, int64_t M) {
  for (int64_t k = 0; k < N; ++k) {
    int8_t m = 0;
    for (int64_t j = 0; j < M; ++j) {
      double v = x[k * M + j];
      if (k > 0 || has_prev) {
        double p = k > 0 ? out[(k - 1) * M + j] : prev[j];
        double lo = p - b[k], hi = p + b[k];
        double r = v;
        if (!(r >= lo)) r = isnan(r) ? r : lo;
        if (!(r <= hi)) r = isnan(r) ? r : hi;
        if (isnan(lo) || isnan(hi)) r = NAN;
        v = r;
      }
      out[k * M + j] = v;
      m |= (v != x[k * M + j]);
    }
    moved[k] = m;
  }
  return 0;
}
"""

_LIBRARY: Any = None

_from_buffer, _addressof = ctypes.c_char.from_buffer, ctypes.addressof


def _addr(a: np.ndarray) -> int:
    """The address of ``a``'s data (C-contiguous): through the buffer protocol, a third of
    ``a.ctypes.data``'s cost (~1 µs against ~3 µs, a dozen per kernel call), which read-only
    and empty arrays keep."""
    try:
        return _addressof(_from_buffer(a))
    except (TypeError, ValueError, BufferError):
        return a.ctypes.data


def _library() -> Any:
    """The loaded C library, or None (not built yet, no compiler, code generation off)."""
    global _LIBRARY
    if _LIBRARY is None:
        from solvers.codegen import SourceLibrary

        _LIBRARY = SourceLibrary("chain_kernels", _SOURCE)
    lib = _LIBRARY.get()
    if lib is not None and not getattr(lib, "_typed", False):
        p, i = ctypes.c_void_p, ctypes.c_int64
        lib.bounded_viterbi.argtypes = [p, p, p, p, p, p, i, i, i, p, p, i, i]
        lib.bounded_viterbi.restype = ctypes.c_int
        lib.clamp_steps.argtypes = [p, p, p, i, p, p, i, i]
        f = ctypes.c_float
        lib.sinusoid_scores.argtypes = [p, p, p, p, p, f, f, f, f, p, i, i]
        lib.sinusoid_scores.restype = ctypes.c_int
        lib.sinusoid_reduced.argtypes = [p, p, p, p, p, f, f, f, f, i, i, i, p, p, p]
        lib.sinusoid_reduced.restype = ctypes.c_int
        lib.sinusoid_row_scores.argtypes = [p, p, p, p, p, f, f, f, f, i, i, i, p, p]
        lib.sinusoid_row_scores.restype = ctypes.c_int
        lib.sinusoid_frame_cells.argtypes = [p, p, p, p, p, f, f, f, f, i, i, p, p, p, i, ctypes.c_double,
                                             p, p, p, p, p, p, p]
        lib.sinusoid_frame_cells.restype = ctypes.c_int
        lib.clamp_steps.restype = ctypes.c_int
        lib._typed = True
    return lib


def available() -> bool:
    """Whether the C library is loaded now (without waiting for a build under way)."""
    return _library() is not None


def wait_built() -> bool:
    """Block until the C library is built (tests, benchmarks); whether it is there."""
    _library()
    return _LIBRARY.get(wait=True) is not None


def table_bands(tables: np.ndarray) -> np.ndarray:
    """``(K, P, 2)`` int64: per row of each ``(K, P, P)`` transition table its first and last
    finite entry (first > last: none), as :func:`bounded_viterbi` scans them."""
    P = tables.shape[-1]
    finite = np.isfinite(tables)  # (K, to, from)
    has = finite.any(axis=2)
    return np.stack([np.where(has, finite.argmax(axis=2), 1), np.where(has, P - 1 - finite[..., ::-1].argmax(axis=2), 0)],
                    axis=-1).astype(np.int64)


def bounded_viterbi(cost: np.ndarray, total0: np.ndarray, tables: np.ndarray, which: np.ndarray, *,
                    compiled: bool | None = None, by_rows: bool = False, band: np.ndarray | None = None
                    ) -> np.ndarray:
    """Best state path of each of ``S`` chains: ``(S, N)`` state indices minimising
    ``Σ_k cost[s, k, x_k] + tables[which[s, k], x_k, x_{k−1}]``.

    Args:
        cost: ``(S, N, P)`` float32 stage costs.
        total0: ``(S, P)`` float32: stage 0's totals (its cost plus any entry cost).
        tables: ``(K, P, P)`` float64 transition costs laid out ``(to, from)``; ``inf`` forbids.
        which: ``(S, N)`` integer: the table into each stage (entry 0 unused).
        compiled: force the C (True) or NumPy (False) path; None: C when built.
        by_rows: in C, scan the transition rows one by one, as it does where a NaN or -inf is
            in the input, instead of along the tables' diagonals (the same result; tests).
        band: :func:`table_bands` of ``tables`` if the caller keeps it (tables reused).

    Totals are kept in float32 between stages (as the stage costs), candidates in float64;
    ties go to the lowest index.
    """
    cost = np.ascontiguousarray(cost, dtype=np.float32)
    S, N, P = cost.shape
    lib = _library() if compiled is not False else None
    if compiled and lib is None:
        raise RuntimeError("chain_kernels C library not available")
    if lib is None:
        return _bounded_viterbi_numpy(cost, total0, tables, which)
    total = np.array(total0, dtype=np.float32, order="C", copy=True)
    tables = np.ascontiguousarray(tables, dtype=np.float64)
    which = np.ascontiguousarray(which, dtype=np.int64)
    back = np.empty((N, S, P), dtype=np.int64)
    path = np.empty((S, N), dtype=np.int64)
    scratch = np.empty((S, P), dtype=np.float32)
    band = table_bands(tables) if band is None else np.ascontiguousarray(band, dtype=np.int64)
    if band.shape != (tables.shape[0], P, 2):
        raise ValueError(f"band of shape {band.shape} for {tables.shape[0]} tables of {P} states")
    if N:
        lib.bounded_viterbi(_addr(cost), _addr(total), _addr(tables), _addr(which),
                            _addr(back), _addr(path), S, N, P, _addr(scratch), _addr(band),
                            band.shape[0], int(by_rows))
    return path.astype(np.intp, copy=False)


def _bounded_viterbi_numpy(cost: np.ndarray, total0: np.ndarray, tables: np.ndarray,
                           which: np.ndarray) -> np.ndarray:
    """:func:`bounded_viterbi` in NumPy (one vectorised stage per Python iteration)."""
    S, N, P = cost.shape
    total = np.array(total0, dtype=np.float32, copy=True)
    back = np.zeros((N, S, P), dtype=np.intp)
    sides = np.arange(S)
    cand = np.empty((S, P, P))  # (S, to, from)
    flat, offset = cand.reshape(-1), (np.arange(S * P) * P).reshape(S, P)
    which = np.asarray(which)
    shared = bool(np.all(which == which[:1]))
    for k in range(1, N):
        if shared:
            np.add(tables[which[0, k]], total[:, None, :], out=cand)
        else:
            for i in range(S):
                np.add(tables[which[i, k]], total[i, None, :], out=cand[i])
        b = cand.argmin(axis=2, out=back[k])
        np.add(flat[offset + b], cost[:, k], out=total)
    path = np.empty((S, N), dtype=np.intp)
    if N == 0:
        return path
    path[:, -1] = np.argmin(total, axis=1)
    for k in range(N - 1, 0, -1):
        path[:, k - 1] = back[k, sides, path[:, k]]
    return path


def clamp_steps(x: np.ndarray, bounds: np.ndarray, previous: np.ndarray | None, *,
                compiled: bool | None = None) -> tuple[np.ndarray, np.ndarray]:
    """``x (N, M)`` with every step into row k within ``bounds[k]`` (per column), in order from
    ``previous (M,)`` (None: row 0 as it is); and ``(N,)`` which rows changed."""
    x = np.ascontiguousarray(x, dtype=float)
    N, M = x.shape
    b = np.ascontiguousarray(bounds, dtype=float).reshape(N)
    lib = _library() if compiled is not False else None
    if compiled and lib is None:
        raise RuntimeError("chain_kernels C library not available")
    if lib is None:
        out = x.copy()
        prev = None if previous is None else np.asarray(previous, dtype=float)
        for k in range(N):
            if prev is not None:
                out[k] = np.clip(out[k], prev - b[k], prev + b[k])
            prev = out[k]
        return out, np.any(out != x, axis=1)
    out = np.empty_like(x)
    moved = np.empty(N, dtype=np.int8)
    prev = np.zeros(M) if previous is None else np.ascontiguousarray(previous, dtype=float).reshape(M)
    if N:
        lib.clamp_steps(_addr(x), _addr(b), _addr(prev), int(previous is not None),
                        _addr(out), _addr(moved), N, M)
    return out, moved.astype(bool)


def sinusoid_scores(tu: np.ndarray, tf: np.ndarray, w: np.ndarray, U: np.ndarray, F: np.ndarray,
                    interval: tuple[float, float]) -> np.ndarray | None:
    """``(n, C)`` float32 ``w − tu·U_c − C0_c − max_{e ∈ interval} (A_c cos e + B_c sin e)`` with
    ``(A | B | C0) = tf · F`` (the arm seed's cell scores, :func:`retarget.mapping.arm_seed.
    _score_chunk`, whose NumPy operations this repeats in float32, one rounding each); or None
    while the C library is not there (the caller's NumPy path then).

    ``tu``/``tf`` ``(n, 3)``, ``w`` ``(n,)``, ``U`` ``(3, C)``, ``F`` ``(3, 3C)``; ``interval``
    (rad, shorter than π): ``max`` is the peak ``hypot(A, B)`` where it lies inside, else the
    better end."""
    lib = _library()
    if lib is None:
        return None
    tu = np.ascontiguousarray(tu, dtype=np.float32)
    tf = np.ascontiguousarray(tf, dtype=np.float32)
    w = np.ascontiguousarray(w, dtype=np.float32)
    U = np.ascontiguousarray(U, dtype=np.float32)
    F = np.ascontiguousarray(F, dtype=np.float32)
    n, C = tu.shape[0], U.shape[1]
    lo, hi = interval
    out = np.empty((n, C), dtype=np.float32)
    if n:  # (the float32 roundings of the interval's cosines and sines, as np.float32() rounds them)
        lib.sinusoid_scores(_addr(tu), _addr(tf), _addr(w), _addr(U), _addr(F),
                            math.cos(lo), math.sin(lo), math.cos(hi), math.sin(hi), _addr(out), n, C)
    return out


def _score_inputs(tu: np.ndarray, tf: np.ndarray, w: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    c = np.ascontiguousarray
    return c(tu, dtype=np.float32), c(tf, dtype=np.float32), c(w, dtype=np.float32)


def _trig(interval: tuple[float, float]) -> tuple[float, float, float, float]:
    """The interval's cosines and sines (ctypes rounds them to float32 as np.float32() does)."""
    lo, hi = interval
    return math.cos(lo), math.sin(lo), math.cos(hi), math.sin(hi)


def roll_major(U: np.ndarray, F: np.ndarray, shape: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    """:func:`sinusoid_scores`' ``U (3, C)`` and ``F (3, 3C)`` of a grid of ``shape = (P, R)``
    pitch-major cells with the cells in roll-major order (cell ``r·P + p``), as
    :func:`sinusoid_reduced` takes them (float32, contiguous)."""
    P, R = shape
    order = (np.arange(P)[None, :] * R + np.arange(R)[:, None]).ravel()  # roll-major -> pitch-major cell
    C = P * R
    U = np.asarray(U, dtype=np.float32)
    F = np.asarray(F, dtype=np.float32)
    return (np.ascontiguousarray(U[:, order]),
            np.ascontiguousarray(np.concatenate([F[:, k * C:(k + 1) * C][:, order] for k in range(3)], axis=1)))


def sinusoid_reduced(tu: np.ndarray, tf: np.ndarray, w: np.ndarray, U_roll_major: np.ndarray,
                     F_roll_major: np.ndarray, interval: tuple[float, float], shape: tuple[int, int]
                     ) -> tuple[np.ndarray, np.ndarray] | None:
    """What the seed's passes need of :func:`sinusoid_scores` on a grid of ``shape = (P, R)``
    cells (pitch-major), without the ``(n, P·R)`` scores themselves: ``(n, P)`` float32 each
    pitch row's minimum over the roll axis (``scores.reshape(n, P, R).min(axis=2)``) and ``(n,)``
    each frame's best cell (``scores.argmin(axis=1)``, a pitch-major index), equal to those
    NumPy reductions of the scores; or None while the C library is not there. Arguments as
    :func:`sinusoid_scores`, but ``U``, ``F`` in roll-major cell order (:func:`roll_major`)."""
    lib = _library()
    if lib is None:
        return None
    tu, tf, w = _score_inputs(tu, tf, w)
    U = np.ascontiguousarray(U_roll_major, dtype=np.float32)
    F = np.ascontiguousarray(F_roll_major, dtype=np.float32)
    P, R = shape
    n = tu.shape[0]
    if U.shape != (3, P * R) or F.shape != (3, 3 * P * R):
        raise ValueError(f"grid shape {shape} does not match {U.shape[1]} cells")
    rowmin = np.empty((n, P), dtype=np.float32)
    best = np.empty(n, dtype=np.int64)
    scratch = np.empty(2 * P * R, dtype=np.float32)  # two frames' scores, kept in cache
    if n:
        lib.sinusoid_reduced(_addr(tu), _addr(tf), _addr(w), _addr(U), _addr(F),
                             *_trig(interval), n, P, R, _addr(scratch), _addr(rowmin), _addr(best))
    return rowmin, best.astype(np.intp, copy=False)


def sinusoid_row_scores(tu: np.ndarray, tf: np.ndarray, w: np.ndarray, U: np.ndarray, F: np.ndarray,
                        interval: tuple[float, float], shape: tuple[int, int], rows: np.ndarray) -> np.ndarray | None:
    """``(n, R)`` float32 :func:`sinusoid_scores` of one pitch row per frame (``rows (n,)``,
    indices into the ``P`` rows of ``shape = (P, R)``): ``scores.reshape(n, P, R)[arange(n),
    rows]``, equal to it; or None while the C library is not there."""
    lib = _library()
    if lib is None:
        return None
    tu, tf, w = _score_inputs(tu, tf, w)
    U = np.ascontiguousarray(U, dtype=np.float32)
    F = np.ascontiguousarray(F, dtype=np.float32)
    P, R = shape
    rows = np.ascontiguousarray(rows, dtype=np.int64)
    n = tu.shape[0]
    if U.shape[1] != P * R or rows.shape != (n,) or (n and (rows.min() < 0 or rows.max() >= P)):
        raise ValueError(f"rows or grid shape {shape} do not match {U.shape[1]} cells of {n} frames")
    out = np.empty((n, R), dtype=np.float32)
    if n:
        lib.sinusoid_row_scores(_addr(tu), _addr(tf), _addr(w), _addr(U), _addr(F),
                                *_trig(interval), n, P, R, _addr(rows), _addr(out))
    return out


class FrameCells:
    """:func:`sinusoid_scores` of one frame and the choice among its cells in one C call:
    the global best cell and the cell of the seed's continuity passes (see the C source),
    for one grid (``U``, ``F``, ``interval``, the ``pitch``/``roll`` axes of its ``(P, R)``
    cells and their ``(to, from)`` transition tables ``trans``, ``absd``: symmetric).
    :meth:`__call__` is None while the C library is not there."""

    def __init__(self, U: np.ndarray, F: np.ndarray, interval: tuple[float, float], pitch: np.ndarray,
                 roll: np.ndarray, tables_pitch: tuple[np.ndarray, np.ndarray],
                 tables_roll: tuple[np.ndarray, np.ndarray]) -> None:
        c = np.ascontiguousarray
        self.U, self.F = c(U, dtype=np.float32), c(F, dtype=np.float32)
        lo, hi = interval
        self.trig = (math.cos(lo), math.sin(lo), math.cos(hi), math.sin(hi))
        self.pitch, self.roll = c(pitch, dtype=float), c(roll, dtype=float)
        self.P, self.R = self.pitch.size, self.roll.size
        self.tables = tuple(c(t, dtype=float) for t in (*tables_pitch, *tables_roll))
        self.scores = np.empty(self.P * self.R, dtype=np.float32)
        self._work = np.empty(max(self.P, self.R), dtype=np.float32)
        self._cells = np.zeros(3, dtype=np.int64)
        self._prev = np.zeros(3)
        self._in = np.zeros(7, dtype=np.float32)  # tu | tf | w
        self._lock = threading.Lock()  # (the buffers are shared: the studio's threads)

    def __call__(self, tu: Any, tf: Any, w: float, previous: np.ndarray | None, bound: float
                 ) -> tuple[int, int, int] | None:
        """``(global cell, pitch index, roll index)`` of one frame (weighted targets ``tu``,
        ``tf``, weight ``w``; ``previous`` the arm pose before it or None; ``bound`` rad)."""
        lib = _library()
        if lib is None:
            return None
        with self._lock:
            return self._call(lib, tu, tf, w, previous, bound)

    def _call(self, lib: Any, tu: Any, tf: Any, w: float, previous: np.ndarray | None, bound: float
              ) -> tuple[int, int, int]:
        x = self._in
        x[:3], x[3:6], x[6] = tu, tf, w
        if previous is not None:
            self._prev[:] = previous
        lib.sinusoid_frame_cells(_addr(x), _addr(x[3:]), _addr(x[6:]), _addr(self.U),
                                 _addr(self.F), *self.trig, self.P, self.R, _addr(self.pitch),
                                 _addr(self.roll), _addr(self._prev), int(previous is not None),
                                 float(bound), *(_addr(t) for t in self.tables), _addr(self.scores),
                                 _addr(self._work), _addr(self._cells))
        g, p, r = self._cells.tolist()
        return g, p, r
