"""The measurement step's CPU kernel in C++: one update, normalize, argmax and image per plane.

Built on first use with the system's C++ compiler (the one inductor needs too; about a second)
into ``~/.cache/activeloc`` and loaded with ``ctypes``; later processes only load it. Each
target's plane (G x G cells, 160 KB at G = 200: it stays in the core's L2) is visited twice:

1. ``u = lb - (residual(field, z))^2 / (2 sigma^2)`` written straight into the output, with the
   maximum of every row;
2. ``u - max`` in place, and ``exp`` of it added into the env's image, only for rows whose
   maximum is within ``log(tiny)`` of the plane's: every other cell's ``exp`` is below the float32
   normal range, and the eager path's clamp at ``-87`` gives it 1.6e-38, which cannot move the
   image's mean (the image's maximum is >= 1).

The argmax is the first row holding the maximum, then the first cell of that row holding it,
which is torch's row-major first maximum. ``exp`` is a degree-6 polynomial after the usual
reduction by powers of two (within 2 ulp of ``torch.exp`` on [-87, 0]), so the compiler can
vectorize the loop.
"""

from __future__ import annotations

import ctypes
import functools
import hashlib
import itertools
import os
import platform
import subprocess
import tempfile
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import torch

from activeloc.sensors import _ATAN_COEFFS

__all__ = ["cpu_kernel", "measure"]

_SOURCE = r"""
#include <cmath>
#include <cstdint>
#include <limits>
#include <vector>

namespace {

constexpr float kFloor = -87.0f;  // ceil(log(float32 tiny)), the eager path's clamp

// Finite math for these two only: it lets the compiler turn the clamp into a vector max.
#define ACTIVELOC_FINITE __attribute__((optimize("finite-math-only", "no-signed-zeros")))

ACTIVELOC_FINITE inline float exp_nonpos(float x) {
  // x in [-87, 0]: x = k ln2 + r with |r| <= ln2 / 2, exp(x) = 2^k exp(r). The truncation of a
  // negative number rounds up, so k = ceil(x / ln2 - 1/2), the nearest integer.
  x = x < kFloor ? kFloor : x;
  const int k = static_cast<int>(x * 1.44269504088896341f - 0.5f);
  const float kf = static_cast<float>(k);
  float r = x - kf * 0.693145751953125f;  // ln2 in two parts (Cody and Waite)
  r = r - kf * 1.428606765330187e-06f;
  float p = 1.3888889e-3f;  // Taylor to r^6: relative error below 2e-7 on |r| <= ln2 / 2
  p = p * r + 8.3333333e-3f;
  p = p * r + 4.1666667e-2f;
  p = p * r + 1.6666667e-1f;
  p = p * r + 0.5f;
  p = p * r + 1.0f;
  p = p * r + 1.0f;
  return p * __builtin_bit_cast(float, (k + 127) << 23);
}

// One row of u = lb + s * residual^2 into dst; returns the row's maximum.
template <bool Periodic>
ACTIVELOC_FINITE float update_row(float* __restrict dst, const float* __restrict lb,
                                  const float* __restrict field, float z, float s, int n) {
  float top = -std::numeric_limits<float>::max();
  for (int c = 0; c < n; ++c) {
    float d = field[c] - z;
    if (Periodic) {
      d = d < 0.0f ? -d : d;
      const float w = 6.283185307179586f - d;  // |residual| = min(|d|, 2 pi - |d|)
      d = w < d ? w : d;
    }
    const float u = lb[c] + s * (d * d);
    dst[c] = u;
    top = u > top ? u : top;
  }
  return top;
}

// The field of one env: atan2 (kind 1, the polynomial of activeloc.sensors.poly_atan2) or hypot
// (kind 2) of (ys[r] - py, xs[c] - px) for every cell.
ACTIVELOC_FINITE void field_row(float* __restrict out, const float* __restrict xs, float dy,
                                float px, int n, int kind) {
  if (kind == 2) {
    for (int c = 0; c < n; ++c) {
      const float dx = xs[c] - px;
      out[c] = std::sqrt(dx * dx + dy * dy);
    }
    return;
  }
  const float ay = dy < 0.0f ? -dy : dy;
  for (int c = 0; c < n; ++c) {
    const float dx = xs[c] - px;
    const float ax = dx < 0.0f ? -dx : dx;
    const float big = ax > ay ? ax : ay;
    const float small = ax > ay ? ay : ax;
    const float t = small / (big > 0.0f ? big : 1.0f);
    const float q = t * t;
    float p = ATAN_C7;
    p = p * q + ATAN_C6;
    p = p * q + ATAN_C5;
    p = p * q + ATAN_C4;
    p = p * q + ATAN_C3;
    p = p * q + ATAN_C2;
    p = p * q + ATAN_C1;
    p = p * q + ATAN_C0;
    p = p * t;
    p = ay > ax ? 1.5707963267948966f - p : p;
    p = dx < 0.0f ? 3.141592653589793f - p : p;
    out[c] = dy < 0.0f ? -p : p;
  }
}

// ir[c] += exp(v[c]) for v <= 0, in its own loop so that it vectorizes.
ACTIVELOC_FINITE void add_exp(float* __restrict ir, const float* __restrict v, int n) {
  for (int c = 0; c < n; ++c) ir[c] += exp_nonpos(v[c]);
}

}  // namespace

// Envs b0 .. b1 - 1 of lb, out: (n, m, G, G); robot: (n, 2); centres: (G,); z: (n, m); cells:
// (n, m, 2) (row, col); image_mean: (n,), written when need_image. All contiguous.
extern "C" void activeloc_measure(const float* lbp, const float* robot, const float* centres,
                                  const float* zp, float* op, int64_t* cp, float* ip, int64_t b0,
                                  int64_t b1, int64_t m, int64_t G, float s, int field_kind,
                                  int periodic, int need_image) {
  const int64_t C = G * G;
  {
    std::vector<float> img(need_image ? C : 0);
    std::vector<float> rowmax(G);
    std::vector<float> field(C);
    for (int64_t b = b0; b < b1; ++b) {
      const float* f = field.data();
      for (int64_t r = 0; r < G; ++r)
        field_row(field.data() + r * G, centres, centres[r] - robot[2 * b + 1], robot[2 * b],
                  static_cast<int>(G), field_kind);
      if (need_image) std::fill(img.begin(), img.end(), 0.0f);
      for (int64_t i = 0; i < m; ++i) {
        const float* src = lbp + (b * m + i) * C;
        float* dst = op + (b * m + i) * C;
        const float zi = zp[b * m + i];
        float peak = -std::numeric_limits<float>::infinity();
        for (int64_t r = 0; r < G; ++r) {
          const float* fr = f + r * G;
          const float* sr = src + r * G;
          float* dr = dst + r * G;
          const float rm = periodic ? update_row<true>(dr, sr, fr, zi, s, static_cast<int>(G))
                                    : update_row<false>(dr, sr, fr, zi, s, static_cast<int>(G));
          rowmax[r] = rm;
          peak = rm > peak ? rm : peak;
        }
        int64_t row = 0;
        while (row < G - 1 && !(rowmax[row] == peak)) ++row;
        int64_t col = 0;
        while (col < G - 1 && !(dst[row * G + col] == peak)) ++col;
        cp[(b * m + i) * 2] = row;
        cp[(b * m + i) * 2 + 1] = col;
        for (int64_t r = 0; r < G; ++r) {
          float* dr = dst + r * G;
#pragma omp simd
          for (int64_t c = 0; c < G; ++c) dr[c] -= peak;
          if (need_image && rowmax[r] - peak >= kFloor)
            add_exp(img.data() + r * G, dr, static_cast<int>(G));
        }
      }
      if (need_image) {
        double total = 0.0;
        float top = 0.0f;
#pragma omp simd reduction(+ : total) reduction(max : top)
        for (int64_t c = 0; c < C; ++c) {
          total += img[c];
          top = img[c] > top ? img[c] : top;
        }
        ip[b] = static_cast<float>(total / static_cast<double>(C) / top);
      }
    }
  }
}
"""


# The bearing field's polynomial, shared with the torch form (activeloc.sensors.poly_atan2).
_SOURCE = "".join(f"#define ATAN_C{i} {c!r}f\n" for i, c in enumerate(_ATAN_COEFFS)) + _SOURCE

_FLAGS = (
    "-O3",
    "-march=native",
    "-mprefer-vector-width=512",
    "-fno-math-errno",
    "-fopenmp-simd",
    "-shared",
    "-fPIC",
)


def _cache_dir() -> Path:
    root = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(root) / "activeloc"


@functools.lru_cache(maxsize=1)
def cpu_kernel() -> ctypes.CDLL:
    """The compiled kernel, built once per source, compiler and machine and cached on disk.

    Raises ``RuntimeError`` if no C++ compiler (``$CXX``, else ``c++``) can build it.
    """
    cxx = os.environ.get("CXX", "c++")
    key = hashlib.sha256(
        "\0".join([_SOURCE, cxx, *_FLAGS, platform.machine(), platform.node()]).encode()
    ).hexdigest()[:16]
    lib = _cache_dir() / f"belief_cpu_{key}.so"
    if not lib.exists():
        lib.parent.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryDirectory(dir=lib.parent) as tmp:
            src, tmp_lib = Path(tmp) / "kernel.cpp", Path(tmp) / "kernel.so"
            src.write_text(_SOURCE)
            try:
                proc = subprocess.run(
                    [cxx, *_FLAGS, str(src), "-o", str(tmp_lib)], capture_output=True, text=True
                )
            except OSError as err:
                raise RuntimeError(f"no C++ compiler {cxx!r} for the CPU belief kernel") from err
            if proc.returncode != 0:
                raise RuntimeError(f"building the CPU belief kernel failed: {proc.stderr[-2000:]}")
            os.replace(tmp_lib, lib)  # atomic: a concurrent build never loads half a file
    dll = ctypes.CDLL(str(lib))
    fn = dll.activeloc_measure
    ptr, i64 = ctypes.c_void_p, ctypes.c_int64
    fn.argtypes = [ptr] * 7 + [i64] * 4 + [ctypes.c_float] + [ctypes.c_int] * 3
    fn.restype = None
    return dll


_POOL: ThreadPoolExecutor | None = None


def _pool(workers: int) -> ThreadPoolExecutor:
    global _POOL
    if _POOL is None or _POOL._max_workers != workers:
        _POOL = ThreadPoolExecutor(max_workers=workers, thread_name_prefix="activeloc-belief")
    return _POOL


def measure(lb, robot, centres, z, out, cells, image_mean, noise_std, field_kind, periodic, need):
    """Run the kernel on a flat batch ``lb`` (n, m, G, G) measured from ``robot`` (n, 2) with
    ``z`` (n, m); ``centres`` (G,) are the cell centres along either axis, ``field_kind`` 1 for
    the bearing (polynomial atan2) and 2 for the range (hypot) field. All contiguous CPU tensors.
    Writes ``out`` (like ``lb``), ``cells`` (the argmax (row, col), int64 (n, m, 2)) and, with
    ``need``, ``image_mean`` (n,).

    The envs are split over ``torch.get_num_threads()`` Python threads (the call releases the
    GIL).
    """
    n, m, G = lb.shape[0], lb.shape[1], lb.shape[-1]
    fn = cpu_kernel().activeloc_measure
    ptrs = [t.data_ptr() for t in (lb, robot, centres, z, out, cells)]
    ptrs.append(image_mean.data_ptr() if need else None)
    rest = (m, G, -0.5 / noise_std**2, field_kind, int(bool(periodic)), int(bool(need)))
    workers = max(1, min(n, torch.get_num_threads()))
    if workers == 1:
        fn(*ptrs, 0, n, *rest)
        return
    bounds = [n * k // workers for k in range(workers + 1)]
    pool = _pool(workers)
    jobs = [pool.submit(fn, *ptrs, lo, hi, *rest) for lo, hi in itertools.pairwise(bounds)]
    for job in jobs:
        job.result()
