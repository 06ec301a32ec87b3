// The measurement step of the histogram filter on the CPU: the arithmetic, free of torch.
// belief_step.cpp wraps measure_env as the torch op activeloc::measure.
//
// For every env of the batch and every target i, with the field f (the sensor's noiseless
// reading of each cell from the robot) and the reading z_i:
//
//   u = log_belief + scale * residual(f, z_i)^2        (scale = -1 / (2 sigma^2))
//
// or, with detections (worlds with limited sensing: q is the env's detection-probability plane,
// shared by its targets, and the floor is activeloc.world.SENSING_FLOOR):
//
//   u = log_belief + log max(q, floor) + scale * residual(f, z_i)^2   (target i detected)
//   u = log_belief + log max(1 - q, floor)                           (target i missed)
//
// then in either case
//   out = u - max(u)                                    (max-normalized log belief)
//   cell = first maximal cell, row-major                (the argmax)
//   centroid = mean (row, col) of the maximal cells     (the estimate's cell; when asked)
//   image = sum_i exp(out_i);  image_mean = mean(image) / max(image)   (when asked)
//   stats_i = mean, std, correlation and entropy of exp(out_i)         (when asked)
//
// Memory traffic is one read of log_belief and one write of out, streamed (non-temporal stores
// where the CPU has them, so the output's cache lines are never fetched). Each env runs in two
// sweeps:
//
//   A. row by row: the field row (in L1, shared by the targets; with detections, also the row's
//      two log factors, and the field only when a target was detected), then u of every target
//      into a
//      per-thread scratch copy of the env (m G^2 floats, in L2 / L3) and the row's maximum;
//      then each target's peak and argmax from the row maxima;
//   B. 16 rows at a time: u - peak of each target streamed to out, then, when the image or
//      the statistics are wanted, exp of the rows within reach of the peak, summed into the
//      block's image (in L1) and into each target's moments.
//
// exp is a degree-6 polynomial after the reduction by powers of two (within 2 ulp of torch.exp
// on [-87, 0]) and atan2 the polynomial of activeloc.sensors.poly_atan2 (coefficients passed in
// by the build as ATAN_C0 .. ATAN_C7), written so that the compiler vectorizes the loops.

#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>
#include <vector>

#if defined(__AVX__)
#include <immintrin.h>
#endif

namespace activeloc {

constexpr float kFloor = -87.0f;  // ceil(log(float32 tiny)), the torch path's clamp
constexpr int64_t kBlock = 16;    // rows per block of sweep B (16 G floats: whole cache lines)

// Finite math for the two reductions only (the running maxima become vector max); on the other
// loops the attribute would drop -fno-math-errno, and sqrt would stop them vectorizing.
#define ACTIVELOC_FINITE __attribute__((optimize("finite-math-only", "no-signed-zeros")))

// exp(x) for x in [lowest, 0], lowest >= log(float32 tiny); x below lowest is taken as lowest.
inline float exp_nonpos_from(float x, float lowest) {
  // x = k ln2 + r with |r| <= ln2 / 2, exp(x) = 2^k exp(r). The truncation of a negative number
  // rounds up, so k = ceil(x / ln2 - 1/2), the nearest integer (>= -126: a normal 2^k).
  x = x < lowest ? lowest : x;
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

inline float exp_nonpos(float x) { return exp_nonpos_from(x, kFloor); }

// The field of one row: atan2 (kind 1, the polynomial) or hypot (kind 2) of (dy, xs[c] - px).
inline void field_row(float* __restrict out, const float* __restrict xs, float dy, float px,
                      int64_t n, int64_t kind) {
  if (kind == 2) {
    for (int64_t c = 0; c < n; ++c) {
      const float dx = xs[c] - px;
      out[c] = std::sqrt(dx * dx + dy * dy);
    }
    return;
  }
  const float ay = dy < 0.0f ? -dy : dy;
  for (int64_t c = 0; c < n; ++c) {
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

// u = lb + s * residual(f, z)^2 into dst; returns the row's maximum.
template <bool Periodic>
ACTIVELOC_FINITE float update_row(float* __restrict dst, const float* __restrict lb,
                                  const float* __restrict f, float z, float s, int64_t n) {
  float top = -std::numeric_limits<float>::max();
  for (int64_t c = 0; c < n; ++c) {
    float d = f[c] - z;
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

// u = lb + (s * residual(f, z)^2 + ld) into dst, a detected target's row; returns its maximum.
template <bool Periodic>
ACTIVELOC_FINITE float update_row_detected(float* __restrict dst, const float* __restrict lb,
                                           const float* __restrict f,
                                           const float* __restrict ld, float z, float s,
                                           int64_t n) {
  float top = -std::numeric_limits<float>::max();
  for (int64_t c = 0; c < n; ++c) {
    float d = f[c] - z;
    if (Periodic) {
      d = d < 0.0f ? -d : d;
      const float w = 6.283185307179586f - d;
      d = w < d ? w : d;
    }
    const float u = lb[c] + (s * (d * d) + ld[c]);
    dst[c] = u;
    top = u > top ? u : top;
  }
  return top;
}

// u = lb + lm into dst, a missed target's row; returns its maximum.
ACTIVELOC_FINITE inline float update_row_missed(float* __restrict dst, const float* __restrict lb,
                                                const float* __restrict lm, int64_t n) {
  float top = -std::numeric_limits<float>::max();
  for (int64_t c = 0; c < n; ++c) {
    const float u = lb[c] + lm[c];
    dst[c] = u;
    top = u > top ? u : top;
  }
  return top;
}

// Sums over one row of e = exp(v), v = u - peak, for the belief's moments: e, e dx, e dx^2 and
// e v, with dx the cells' x relative to the peak's.
struct RowSums {
  double e = 0.0, ex = 0.0, exx = 0.0, ev = 0.0;
};

// img += e (unless img is null) and, unless sums is null, the row's sums, over cells [c0, n).
inline void exp_row_generic(float* __restrict img, const float* __restrict u, float peak,
                            const float* __restrict dx, RowSums* sums, int64_t c0, int64_t n) {
  for (int64_t c = c0; c < n; ++c) {
    const float v = u[c] - peak, e = exp_nonpos(v);
    if (img != nullptr) img[c] += e;
    if (sums != nullptr) {
      sums->e += e;
      sums->ex += e * dx[c];
      sums->exx += e * dx[c] * dx[c];
      sums->ev += e * v;
    }
  }
}

#if defined(__AVX2__) && defined(__FMA__)
// The image's exp in AVX2, 8 cells at a time, skipping the 8-cell groups whose every cell is
// below cut (see measure_env). The compiler vectorizes every other loop here by itself.
inline __m256 exp8_from(__m256 x, float lowest) {  // exp_nonpos_from on 8 lanes, the same steps
  x = _mm256_max_ps(x, _mm256_set1_ps(lowest));
  const __m256 k = _mm256_round_ps(_mm256_mul_ps(x, _mm256_set1_ps(1.44269504088896341f)),
                                   _MM_FROUND_TO_NEAREST_INT | _MM_FROUND_NO_EXC);
  __m256 r = _mm256_fnmadd_ps(k, _mm256_set1_ps(0.693145751953125f), x);
  r = _mm256_fnmadd_ps(k, _mm256_set1_ps(1.428606765330187e-06f), r);
  __m256 p = _mm256_set1_ps(1.3888889e-3f);
  p = _mm256_fmadd_ps(p, r, _mm256_set1_ps(8.3333333e-3f));
  p = _mm256_fmadd_ps(p, r, _mm256_set1_ps(4.1666667e-2f));
  p = _mm256_fmadd_ps(p, r, _mm256_set1_ps(1.6666667e-1f));
  p = _mm256_fmadd_ps(p, r, _mm256_set1_ps(0.5f));
  p = _mm256_fmadd_ps(p, r, _mm256_set1_ps(1.0f));
  p = _mm256_fmadd_ps(p, r, _mm256_set1_ps(1.0f));
  const __m256i e = _mm256_slli_epi32(_mm256_add_epi32(_mm256_cvtps_epi32(k), _mm256_set1_epi32(127)), 23);
  return _mm256_mul_ps(p, _mm256_castsi256_ps(e));
}

inline __m256 exp8_nonpos(__m256 x) { return exp8_from(x, kFloor); }

// The first and last 8-cell group of u - peak with a cell at or above cut, scanning in from
// each end (so a row lit across costs nothing here, and a branch mispredicts once per end);
// lo > hi when there is none. The groups cover the first n - n % 8 cells.
inline void lit_span(const float* __restrict u, float peak, float cut, int64_t n, int64_t* lo,
                     int64_t* hi) {
  const __m256 floor = _mm256_set1_ps(peak + cut);  // u >= peak + cut: at or above cut
  auto lit = [&](int64_t c) {
    return _mm256_movemask_ps(_mm256_cmp_ps(_mm256_loadu_ps(u + c), floor, _CMP_GE_OQ)) != 0;
  };
  const int64_t end = n - n % 8;
  int64_t first = 0;
  while (first < end && !lit(first)) first += 8;
  int64_t last = end - 8;
  while (last >= first && !lit(last)) last -= 8;
  *lo = first;
  *hi = last;
}

inline double lane_sum(__m256 x) {
  float lanes[8];
  _mm256_storeu_ps(lanes, x);
  double total = 0.0;
  for (float v : lanes) total += v;
  return total;
}

// exp_row_generic on the 8-cell groups with a cell at or above cut (and the tail).
inline void exp_row(float* __restrict img, const float* __restrict u, float peak, float cut,
                    const float* __restrict dx, RowSums* sums, int64_t n) {
  int64_t lo, hi;
  lit_span(u, peak, cut, n, &lo, &hi);
  const __m256 vp = _mm256_set1_ps(peak);
  __m256 ae = _mm256_setzero_ps(), aex = ae, aexx = ae, aev = ae;
  for (int64_t g = lo; g <= hi; g += 8) {
    const __m256 v = _mm256_sub_ps(_mm256_loadu_ps(u + g), vp);
    const __m256 e = exp8_nonpos(v);
    if (img != nullptr) _mm256_storeu_ps(img + g, _mm256_add_ps(_mm256_loadu_ps(img + g), e));
    if (sums != nullptr) {
      const __m256 d = _mm256_loadu_ps(dx + g), ed = _mm256_mul_ps(e, d);
      ae = _mm256_add_ps(ae, e);
      aex = _mm256_add_ps(aex, ed);
      aexx = _mm256_fmadd_ps(ed, d, aexx);
      aev = _mm256_fmadd_ps(e, v, aev);
    }
  }
  if (sums != nullptr) {
    sums->e += lane_sum(ae);
    sums->ex += lane_sum(aex);
    sums->exx += lane_sum(aexx);
    sums->ev += lane_sum(aev);
  }
  exp_row_generic(img, u, peak, dx, sums, n - n % 8, n);
}

#else
inline void exp_row(float* __restrict img, const float* __restrict u, float peak, float,
                    const float* __restrict dx, RowSums* sums, int64_t n) {
  exp_row_generic(img, u, peak, dx, sums, 0, n);
}

#endif

// The sum (in double) and, into *top, the maximum of n non-negative floats.
ACTIVELOC_FINITE double sum_and_max(const float* __restrict x, int64_t n, float* top) {
  double total = 0.0;
  float high = 0.0f;
#pragma omp simd reduction(+ : total) reduction(max : high)
  for (int64_t c = 0; c < n; ++c) {
    total += x[c];
    high = x[c] > high ? x[c] : high;
  }
  *top = high;
  return total;
}

// dst = src - shift over n floats, with non-temporal stores where the CPU has them: the
// output is written once and read by nobody in this step, so its lines need not be fetched.
inline void stream_shift(float* __restrict dst, const float* __restrict src, float shift,
                         int64_t n) {
#if defined(__AVX__)
  int64_t c = 0;
  while (c < n && (reinterpret_cast<uintptr_t>(dst + c) & 31) != 0) {
    dst[c] = src[c] - shift;
    ++c;
  }
  const __m256 vs = _mm256_set1_ps(shift);
  for (; c + 8 <= n; c += 8) _mm256_stream_ps(dst + c, _mm256_sub_ps(_mm256_loadu_ps(src + c), vs));
  for (; c < n; ++c) dst[c] = src[c] - shift;
#else
  for (int64_t c = 0; c < n; ++c) dst[c] = src[c] - shift;
#endif
}

inline void stream_fence() {
#if defined(__AVX__)
  _mm_sfence();  // the streamed stores are visible before the op returns
#endif
}

// log(x) for normal x > 0: x = 2^e m with m in [sqrt(1/2), sqrt(2)), log(1 + f) = f - f^2 / 2
// + f^3 P(f) with f = m - 1 (P fitted on that interval: within 4e-8 of log1p).
inline float log_pos(float x) {
  int bits = __builtin_bit_cast(int, x);
  int e = ((bits >> 23) & 0xff) - 127;
  float m = __builtin_bit_cast(float, (bits & 0x007fffff) | 0x3f800000);
  if (m > 1.41421356f) {
    m *= 0.5f;
    e += 1;
  }
  const float f = m - 1.0f;
  float p = -0.0810227021574974f;
  p = p * f + 0.1271267831325531f;
  p = p * f - 0.12972144782543182f;
  p = p * f + 0.14202114939689636f;
  p = p * f - 0.166422501206398f;
  p = p * f + 0.20001471042633057f;
  p = p * f - 0.2500029504299164f;
  p = p * f + 0.333333283662796f;
  const float f2 = f * f;
  return (f - 0.5f * f2 + f2 * f * p) + static_cast<float>(e) * 0.693147180559945f;
}

#if defined(__AVX2__) && defined(__FMA__)
// log_pos on 8 lanes, the same steps.
inline __m256 log8_pos(__m256 x) {
  const __m256 one = _mm256_set1_ps(1.0f);
  const __m256 sqrt2 = _mm256_set1_ps(1.41421356f), half = _mm256_set1_ps(0.5f);
  const __m256i bits = _mm256_castps_si256(x);
  __m256 e = _mm256_cvtepi32_ps(
      _mm256_sub_epi32(_mm256_srli_epi32(bits, 23), _mm256_set1_epi32(127)));
  __m256 m = _mm256_castsi256_ps(_mm256_or_si256(
      _mm256_and_si256(bits, _mm256_set1_epi32(0x007fffff)), _mm256_set1_epi32(0x3f800000)));
  const __m256 big = _mm256_cmp_ps(m, sqrt2, _CMP_GT_OQ);
  m = _mm256_blendv_ps(m, _mm256_mul_ps(m, half), big);
  e = _mm256_add_ps(e, _mm256_and_ps(big, one));
  const __m256 f = _mm256_sub_ps(m, one), f2 = _mm256_mul_ps(f, f);
  __m256 p = _mm256_set1_ps(-0.0810227021574974f);
  p = _mm256_fmadd_ps(p, f, _mm256_set1_ps(0.1271267831325531f));
  p = _mm256_fmadd_ps(p, f, _mm256_set1_ps(-0.12972144782543182f));
  p = _mm256_fmadd_ps(p, f, _mm256_set1_ps(0.14202114939689636f));
  p = _mm256_fmadd_ps(p, f, _mm256_set1_ps(-0.166422501206398f));
  p = _mm256_fmadd_ps(p, f, _mm256_set1_ps(0.20001471042633057f));
  p = _mm256_fmadd_ps(p, f, _mm256_set1_ps(-0.2500029504299164f));
  p = _mm256_fmadd_ps(p, f, _mm256_set1_ps(0.333333283662796f));
  const __m256 y = _mm256_fmadd_ps(_mm256_mul_ps(f2, f), p, _mm256_fnmadd_ps(half, f2, f));
  return _mm256_fmadd_ps(e, _mm256_set1_ps(0.693147180559945f), y);
}
#endif

// The two log factors of one row of the detection plane q: ld = log max(q, floor) (a detected
// target) and lm = log max(1 - q, floor) (a missed one), each only where asked for.
//
// q is mostly made of runs of one value (0 out of sight, the detection probability in sight,
// unless it decays with distance), so an 8-cell group of one value takes the logs of the last
// such group (kept in *cache between rows) instead of computing them again.
constexpr float kSensingFloor = 1e-6f;  // activeloc.world.SENSING_FLOOR

#if defined(__AVX2__) && defined(__FMA__)
struct LogCache {
  __m256 q, ld, lm;
};

inline void logs8(__m256 x, __m256* ld, __m256* lm) {
  const __m256 floor = _mm256_set1_ps(kSensingFloor);
  *ld = log8_pos(_mm256_max_ps(x, floor));
  *lm = log8_pos(_mm256_max_ps(_mm256_sub_ps(_mm256_set1_ps(1.0f), x), floor));
}

inline LogCache log_cache() {  // starts with q = 0
  LogCache c;
  c.q = _mm256_setzero_ps();
  logs8(c.q, &c.ld, &c.lm);
  return c;
}
#else
struct LogCache {};
inline LogCache log_cache() { return {}; }
#endif

inline void sensing_logs_row(float* __restrict ld, float* __restrict lm, const float* __restrict q,
                             int64_t n, LogCache* cache) {
  int64_t c = 0;
#if defined(__AVX2__) && defined(__FMA__)
  for (; c + 8 <= n; c += 8) {
    const __m256 x = _mm256_loadu_ps(q + c);
    if (_mm256_movemask_ps(_mm256_cmp_ps(x, cache->q, _CMP_EQ_OQ)) != 0xff) {
      __m256 a, b;
      logs8(x, &a, &b);
      const __m256 first = _mm256_permutevar8x32_ps(x, _mm256_setzero_si256());
      if (_mm256_movemask_ps(_mm256_cmp_ps(x, first, _CMP_EQ_OQ)) != 0xff) {
        _mm256_storeu_ps(ld + c, a);
        _mm256_storeu_ps(lm + c, b);
        continue;
      }
      *cache = {x, a, b};  // a group of one value: the next ones of that value reuse it
    }
    _mm256_storeu_ps(ld + c, cache->ld);
    _mm256_storeu_ps(lm + c, cache->lm);
  }
#else
  (void)cache;
#endif
  for (; c < n; ++c) {
    const float x = q[c], y = 1.0f - x;
    ld[c] = log_pos(x > kSensingFloor ? x : kSensingFloor);
    lm[c] = log_pos(y > kSensingFloor ? y : kSensingFloor);
  }
}

// One env's inputs and outputs: log_belief and out (m, G, G), robot (2,), z (m,), cells
// (m, 2), image_mean (a float) and stats (m, 6: mean x, mean y, std x, std y, correlation,
// entropy), each null when not wanted; with detections, detected (m) and the detection
// probability plane q (G, G), else both null.
struct Env {
  const float* lb;
  const float* robot;
  const float* z;
  float* out;
  int64_t* cells;
  float* image_mean;
  float* stats;
  const bool* detected = nullptr;
  const float* q = nullptr;
  float* centroid = nullptr;  // (m, 2): mean (row, col) of each target's maximal cells
};

struct Problem {
  const float* xs;  // cell centres along either axis (G,)
  int64_t m, G;
  float s;  // -1 / (2 sigma^2)
  int64_t kind;  // 1 bearing, 2 range
  bool periodic;
};

// Per-thread working memory: u (m G^2) and the row maxima (m G), the peaks (m), the field row,
// and a block of rows for the image and the streamed stores.
struct Scratch {
  std::vector<float> u, rowmax, peak, field, img, dx, ld, lm;
  std::vector<double> moments;  // per target: e, e dx, e dx^2, e dy, e dy^2, e dx dy, e v
};

inline Scratch& scratch_for(int64_t m, int64_t G) {
  thread_local Scratch s;  // one per thread, kept between calls: no allocation per step
  const size_t cells = static_cast<size_t>(m * G * G);
  if (s.u.size() < cells) s.u.resize(cells);
  if (s.rowmax.size() < static_cast<size_t>(m * G)) s.rowmax.resize(m * G);
  if (s.peak.size() < static_cast<size_t>(m)) s.peak.resize(m);
  if (s.field.size() < static_cast<size_t>(G)) {
    s.field.resize(G);
    s.ld.resize(G);
    s.lm.resize(G);
  }
  if (s.img.size() < static_cast<size_t>(kBlock * G)) s.img.resize(kBlock * G);
  if (s.dx.size() < static_cast<size_t>(m * G)) s.dx.resize(m * G);
  if (s.moments.size() < static_cast<size_t>(7 * m)) s.moments.resize(7 * m);
  return s;
}

// The measurement step of one env (see the header comment).
inline void measure_env(const Problem& p, const Env& e) {
  Scratch& w = scratch_for(p.m, p.G);
  const int64_t G = p.G, C = G * G;
  float* u = w.u.data();
  float* rowmax = w.rowmax.data();
  float* field = w.field.data();
  // A: u and the row maxima.
  if (e.q == nullptr) {
    for (int64_t r = 0; r < G; ++r) {
      field_row(field, p.xs, p.xs[r] - e.robot[1], e.robot[0], G, p.kind);
      for (int64_t i = 0; i < p.m; ++i) {
        const int64_t at = i * C + r * G;
        rowmax[i * G + r] = p.periodic
                                ? update_row<true>(u + at, e.lb + at, field, e.z[i], p.s, G)
                                : update_row<false>(u + at, e.lb + at, field, e.z[i], p.s, G);
      }
    }
  } else {  // with detections: the field and each log factor only where a target needs it
    bool any_detected = false;
    for (int64_t i = 0; i < p.m; ++i) any_detected = any_detected || e.detected[i];
    float* ld = w.ld.data();
    float* lm = w.lm.data();
    LogCache cache = log_cache();
    for (int64_t r = 0; r < G; ++r) {
      sensing_logs_row(ld, lm, e.q + r * G, G, &cache);
      if (any_detected) field_row(field, p.xs, p.xs[r] - e.robot[1], e.robot[0], G, p.kind);
      for (int64_t i = 0; i < p.m; ++i) {
        const int64_t at = i * C + r * G;
        float top;
        if (!e.detected[i])
          top = update_row_missed(u + at, e.lb + at, lm, G);
        else if (p.periodic)
          top = update_row_detected<true>(u + at, e.lb + at, field, ld, e.z[i], p.s, G);
        else
          top = update_row_detected<false>(u + at, e.lb + at, field, ld, e.z[i], p.s, G);
        rowmax[i * G + r] = top;
      }
    }
  }
  // Each target's peak and its first maximal cell (row-major, as torch's argmax).
  for (int64_t i = 0; i < p.m; ++i) {
    const float* rm = rowmax + i * G;
    float top = -std::numeric_limits<float>::infinity();
    for (int64_t r = 0; r < G; ++r) top = rm[r] > top ? rm[r] : top;
    w.peak[i] = top;
    int64_t row = 0;
    while (row < G - 1 && !(rm[row] == top)) ++row;
    const float* line = u + i * C + row * G;
    int64_t col = 0;
    while (col < G - 1 && !(line[col] == top)) ++col;
    e.cells[2 * i] = row;
    e.cells[2 * i + 1] = col;
    if (e.centroid != nullptr) {  // the maximal cells from the first one on
      double rows = 0.0, cols = 0.0, count = 0.0;
      for (int64_t r = row; r < G; ++r) {
        if (!(rm[r] == top)) continue;
        const float* at = u + i * C + r * G;
        for (int64_t c = (r == row ? col : 0); c < G; ++c) {
          if (at[c] == top) {
            rows += static_cast<double>(r);
            cols += static_cast<double>(c);
            count += 1.0;
          }
        }
      }
      e.centroid[2 * i] = count > 0 ? static_cast<float>(rows / count) : static_cast<float>(row);
      e.centroid[2 * i + 1] = count > 0 ? static_cast<float>(cols / count) : static_cast<float>(col);
    }
  }
  // B: kBlock rows at a time, each target's block of the normalized belief streamed out in
  // one burst (a contiguous span: streaming row by row, or with other work between the stores,
  // was twice as slow on the project's AMD EPYC), then the image of the block, in L1, summed,
  // and the moments of each target.
  //
  // The image leaves out the cells below cut: together (m G^2 at most, each < e^cut) they hold
  // less than 2^-24 of the image's sum, which is >= 1 (every peak cell is e^0), so less than its
  // float32 rounding. Rows with no cell at or above cut are skipped whole. The moments weigh
  // the far cells by their squared distance, so with them the cut is log(float32 tiny), as in
  // the torch step.
  const bool image = e.image_mean != nullptr, stats = e.stats != nullptr;
  const float cut =
      stats ? kFloor
            : std::max(kFloor, std::log(std::ldexp(1.0f, -24) / static_cast<float>(p.m * C)));
  double total = 0.0;
  float brightest = 0.0f;
  float* img = w.img.data();
  if (stats) {
    std::fill(w.moments.begin(), w.moments.begin() + 7 * p.m, 0.0);
    for (int64_t i = 0; i < p.m; ++i)
      for (int64_t c = 0; c < G; ++c) w.dx[i * G + c] = p.xs[c] - p.xs[e.cells[2 * i + 1]];
  }
  for (int64_t r0 = 0; r0 < G; r0 += kBlock) {
    const int64_t rows = std::min(kBlock, G - r0), span = rows * G;
    for (int64_t i = 0; i < p.m; ++i)
      stream_shift(e.out + i * C + r0 * G, u + i * C + r0 * G, w.peak[i], span);
    if (!image && !stats) continue;
    if (image) std::fill(img, img + span, 0.0f);
    for (int64_t i = 0; i < p.m; ++i) {
      double* mo = w.moments.data() + 7 * i;
      for (int64_t r = 0; r < rows; ++r) {
        if (rowmax[i * G + r0 + r] - w.peak[i] < cut) continue;
        RowSums sums;
        exp_row(image ? img + r * G : nullptr, u + i * C + (r0 + r) * G, w.peak[i], cut,
                w.dx.data() + i * G, stats ? &sums : nullptr, G);
        if (!stats) continue;
        const double dy = p.xs[r0 + r] - p.xs[e.cells[2 * i]];
        mo[0] += sums.e;
        mo[1] += sums.ex;
        mo[2] += sums.exx;
        mo[3] += sums.e * dy;
        mo[4] += sums.e * dy * dy;
        mo[5] += sums.ex * dy;
        mo[6] += sums.ev;
      }
    }
    if (image) {
      float top = 0.0f;
      total += sum_and_max(img, span, &top);
      brightest = top > brightest ? top : brightest;
    }
  }
  if (image) *e.image_mean = static_cast<float>(total / static_cast<double>(C) / brightest);
  if (stats)
    for (int64_t i = 0; i < p.m; ++i) {
      // Moments about the peak cell, so a belief on one cell has a spread of exactly 0.
      const double* mo = w.moments.data() + 7 * i;
      const double z = mo[0], mx = mo[1] / z, my = mo[3] / z;
      const double vx = std::max(0.0, mo[2] / z - mx * mx), vy = std::max(0.0, mo[4] / z - my * my);
      const double sx = std::sqrt(vx), sy = std::sqrt(vy), cov = mo[5] / z - mx * my;
      const double corr = sx * sy > 0.0 ? std::clamp(cov / (sx * sy), -1.0, 1.0) : 0.0;
      float* out = e.stats + 6 * i;
      out[0] = static_cast<float>(p.xs[e.cells[2 * i + 1]] + mx);
      out[1] = static_cast<float>(p.xs[e.cells[2 * i]] + my);
      out[2] = static_cast<float>(sx);
      out[3] = static_cast<float>(sy);
      out[4] = static_cast<float>(corr);
      out[5] = static_cast<float>(std::log(z) - mo[6] / z);
    }
}


// ----------------------------------------------------------------------------- the prediction
// predict_plane: the Bayes prediction of one target's belief for Brownian motion, as
// activeloc.belief.predict computes it: h = exp(l - max l), blurred along each axis by the
// kernel k (2 r + 1 taps, r < G) with the walls' mirror images (cell i's images at -1 - i and
// 2 G - 1 - i), floored at float32's tiny, back to log and max-normalized. exp gives 0 where
// torch's would be subnormal: every blurred value below tiny is floored to it all the same.

constexpr float kTinyLog = -87.33654475f;  // log(float32 tiny)

inline float exp_or_zero(float x) {  // exp(x) for x <= 0, and 0 below log(tiny)
  const float e = exp_nonpos_from(x, kTinyLog);  // both computed: the loop stays a vector loop
  return x < kTinyLog ? 0.0f : e;
}

inline void exp_or_zero_shifted(float* __restrict h, const float* __restrict l, float peak,
                                int64_t n) {
  int64_t c = 0;
#if defined(__AVX2__) && defined(__FMA__)
  const __m256 vp = _mm256_set1_ps(peak), low = _mm256_set1_ps(kTinyLog);
  for (; c + 8 <= n; c += 8) {
    const __m256 x = _mm256_sub_ps(_mm256_loadu_ps(l + c), vp);
    const __m256 e = exp8_from(x, kTinyLog);
    _mm256_storeu_ps(h + c, _mm256_and_ps(e, _mm256_cmp_ps(x, low, _CMP_GE_OQ)));
  }
#endif
  for (; c < n; ++c) h[c] = exp_or_zero(l[c] - peak);
}

inline void floor_log(float* __restrict x, int64_t n) {
  const float tiny = std::numeric_limits<float>::min();
  int64_t c = 0;
#if defined(__AVX2__) && defined(__FMA__)
  const __m256 vt = _mm256_set1_ps(tiny);
  for (; c + 8 <= n; c += 8)
    _mm256_storeu_ps(x + c, log8_pos(_mm256_max_ps(_mm256_loadu_ps(x + c), vt)));
#endif
  for (; c < n; ++c) x[c] = log_pos(x[c] > tiny ? x[c] : tiny);
}

struct PredictScratch {
  std::vector<float> h, rows, pad;
  std::vector<const float*> along, from;
};

// out[c] = sum_t k[t] from[t][c] for c < n: each output's taps summed in a register, 32 and
// then 8 outputs at a time (the compiler would vectorize the taps instead).
inline void taps_from(float* __restrict out, const float* const* from, const float* __restrict k,
                      int64_t taps, int64_t n) {
  int64_t c = 0;
#if defined(__AVX2__) && defined(__FMA__)
  for (; c + 32 <= n; c += 32) {
    __m256 a0 = _mm256_setzero_ps(), a1 = a0, a2 = a0, a3 = a0;
    for (int64_t t = 0; t < taps; ++t) {
      const __m256 kt = _mm256_set1_ps(k[t]);
      const float* xt = from[t] + c;
      a0 = _mm256_fmadd_ps(kt, _mm256_loadu_ps(xt), a0);
      a1 = _mm256_fmadd_ps(kt, _mm256_loadu_ps(xt + 8), a1);
      a2 = _mm256_fmadd_ps(kt, _mm256_loadu_ps(xt + 16), a2);
      a3 = _mm256_fmadd_ps(kt, _mm256_loadu_ps(xt + 24), a3);
    }
    _mm256_storeu_ps(out + c, a0);
    _mm256_storeu_ps(out + c + 8, a1);
    _mm256_storeu_ps(out + c + 16, a2);
    _mm256_storeu_ps(out + c + 24, a3);
  }
  for (; c + 8 <= n; c += 8) {
    __m256 acc = _mm256_setzero_ps();
    for (int64_t t = 0; t < taps; ++t)
      acc = _mm256_fmadd_ps(_mm256_set1_ps(k[t]), _mm256_loadu_ps(from[t] + c), acc);
    _mm256_storeu_ps(out + c, acc);
  }
#endif
  for (; c < n; ++c) {
    float acc = 0.0f;
    for (int64_t t = 0; t < taps; ++t) acc += k[t] * from[t][c];
    out[c] = acc;
  }
}

inline PredictScratch& predict_scratch(int64_t G, int64_t r) {
  thread_local PredictScratch s;
  if (s.h.size() < static_cast<size_t>(G * G)) {
    s.h.resize(G * G);
    s.rows.resize(G * G);
  }
  if (s.pad.size() < static_cast<size_t>(G + 2 * r)) s.pad.resize(G + 2 * r);
  return s;
}

inline int64_t mirror(int64_t i, int64_t G) { return i < 0 ? -1 - i : (i >= G ? 2 * G - 1 - i : i); }

ACTIVELOC_FINITE inline float max_of(const float* __restrict x, int64_t n) {
  float top = -std::numeric_limits<float>::infinity();
  for (int64_t c = 0; c < n; ++c) top = x[c] > top ? x[c] : top;
  return top;
}

inline void predict_plane(const float* __restrict lb, float* __restrict out,
                          const float* __restrict k, int64_t r, int64_t G) {
  PredictScratch& w = predict_scratch(G, r);
  const int64_t C = G * G, taps = 2 * r + 1;
  float* h = w.h.data();
  float* rows = w.rows.data();
  float* pad = w.pad.data();
  const float peak = max_of(lb, C);
  exp_or_zero_shifted(h, lb, peak, C);
  // Along x: each row padded with its mirror images, then the taps.
  std::vector<const float*>& along = w.along;
  along.resize(taps);
  for (int64_t t = 0; t < taps; ++t) along[t] = pad + t;
  for (int64_t i = 0; i < G; ++i) {
    const float* hi = h + i * G;
    std::memcpy(pad + r, hi, static_cast<size_t>(G) * sizeof(float));
    for (int64_t j = 0; j < r; ++j) {
      pad[r - 1 - j] = hi[j];          // cell -1 - j mirrors cell j
      pad[r + G + j] = hi[G - 1 - j];  // cell G + j mirrors cell G - 1 - j
    }
    taps_from(rows + i * G, along.data(), k, taps, G);
  }
  // Along y: row i of the result from rows i - r .. i + r (mirrored), into h.
  std::vector<const float*>& from = w.from;
  from.resize(taps);
  for (int64_t i = 0; i < G; ++i) {
    for (int64_t t = 0; t < taps; ++t) from[t] = rows + mirror(i + t - r, G) * G;
    taps_from(h + i * G, from.data(), k, taps, G);
  }
  floor_log(h, C);  // log(max(v, tiny)) in place
  stream_shift(out, h, max_of(h, C), C);
}


// ------------------------------------------------------------------------ the detection plane
// detection_env: q(v) = p_d(|v - p|) visible(v) at every cell centre v of one env, as
// activeloc.world.detection_plane computes it (row = y, column = x), seen from the robot p with
// heading h: visible(v) is |v - p| <= max_range, |wrap(atan2(v - p) - h)| <= fov / 2 and, with
// line of sight, no disc crossed by the segment from p to v; p_d(d) = prob, or prob exp(-d /
// decay).
//
// A cell decided by a formula is decided by the torch form's float32 formula (each product
// rounded, no fused multiply-adds), but most cells are decided from intervals instead:
//
//   * the range: per row, the columns within reach (in double, with a margin), the formula on
//     those (vectorized), 0 on the others;
//   * the field of view: along a row the bearing is monotone, so the cells within the fov
//     narrowed and widened by 2e-5 rad are at most two column intervals each (from the cot of
//     the edges' bearings, once per env): the formula on the difference, 0 outside the wider;
//   * each disc: its shadow (the points the disc hides) is convex, the cone of the tangents
//     from p beyond the tangent points' chord, together with the disc, so its cells of a row
//     are one interval, computed in double for the disc grown and shrunk by a margin; 0 inside
//     the shrunk one's, the formula on the rest of the grown one's, nothing elsewhere. A robot
//     within a margin of a disc (or inside it) has the formula on every cell.
//
// The margins are 10 to 100 times the formula's float32 rounding, so the decisions are the
// torch form's, except where a cell lies within rounding of an edge (there the two float
// computations may differ by their last bits: atan2 and exp are not torch's). The plane is
// made in a per-thread scratch (L2) and streamed out.

constexpr float kPiF = 3.14159265358979323846f;      // float32(pi), as torch casts math.pi
constexpr float kTwoPiF = 6.28318530717958647692f;   // float32(2 pi)
constexpr double kPi = 3.14159265358979323846;
constexpr double kFovMargin = 2e-5;                  // radians

// Keeps v as rounded (no contraction of the product it holds into a later add).
#if defined(__x86_64__) || defined(__i386__)
#define ACTIVELOC_ROUNDED(v) asm("" : "+x"(v))
#elif defined(__aarch64__)
#define ACTIVELOC_ROUNDED(v) asm("" : "+w"(v))
#else
#define ACTIVELOC_ROUNDED(v) asm volatile("" : "+m"(v))
#endif

inline float mul_r(float a, float b) {
  float p = a * b;
  ACTIVELOC_ROUNDED(p);
  return p;
}

struct SensingProblem {
  const float* xs;  // cell centres along either axis (G,)
  int64_t G, K;
  bool has_range;
  double range;
  float range2;  // float32(range^2), as torch compares
  bool has_fov;
  double half_fov;  // float32(fov / 2), widened to double
  float half_fov_f;
  bool los;
  float prob;
  bool has_decay;
  float decay;
};

struct SensingEnv {
  const float* robot;  // (2,)
  float heading;
  const float* discs;  // (K, 3): x, y, radius (radius 0: none)
  float* out;          // (G, G)
};

// The torch form's fov test of one cell offset (ux, uy): remainder(atan2 - h + pi, 2 pi) - pi.
inline bool fov_seen(float ux, float uy, float heading, float half) {
  const float t = (std::atan2(uy, ux) - heading) + kPiF;
  float m = std::fmod(t, kTwoPiF);
  if (m != 0.0f && m < 0.0f) m += kTwoPiF;
  const float off = m - kPiF;
  return (off < 0.0f ? -off : off) <= half;
}

// The torch form's line-of-sight test (world.segment_blocked) of one cell offset u against one
// disc at offset w with squared radius r2.
inline bool los_blocked(float ux, float uy, float uu, float wx, float wy, float r2) {
  const float dot = mul_r(ux, wx) + mul_r(uy, wy);
  const float cross = mul_r(ux, wy) - mul_r(uy, wx);
  const float ex = ux - wx, ey = uy - wy;
  const bool near = dot < uu || mul_r(ex, ex) + mul_r(ey, ey) < r2;
  return mul_r(cross, cross) < mul_r(r2, uu) && dot > 0.0f && near;
}

// world.segment_blocked for one robot p (2,) and n points (n, 2) against K discs (K, 3): out[j]
// = whether the segment from p to point j crosses a disc. The torch form's float32 formula,
// each product and sum rounded as torch rounds them (no fused multiply-adds: the attribute),
// one disc at a time over contiguous rows of the points' offsets, so the loop vectorizes.
__attribute__((optimize("fp-contract=off"))) inline void segment_blocked_item(
    const float* __restrict robot, const float* __restrict points, int64_t n,
    const float* __restrict discs, int64_t K, float* __restrict ux, float* __restrict uy,
    float* __restrict uu, uint8_t* __restrict out) {
  const float px = robot[0], py = robot[1];
  for (int64_t j = 0; j < n; ++j) {
    ux[j] = points[2 * j] - px;
    uy[j] = points[2 * j + 1] - py;
    uu[j] = ux[j] * ux[j] + uy[j] * uy[j];
    out[j] = 0;
  }
  for (int64_t k = 0; k < K; ++k) {
    const float wx = discs[3 * k] - px, wy = discs[3 * k + 1] - py;
    const float r2 = discs[3 * k + 2] * discs[3 * k + 2];
    for (int64_t j = 0; j < n; ++j) {
      const float dot = ux[j] * wx + uy[j] * wy;
      const float cross = ux[j] * wy - uy[j] * wx;
      const float ex = ux[j] - wx, ey = uy[j] - wy;
      const bool near = (dot < uu[j]) | (ex * ex + ey * ey < r2);
      out[j] |= static_cast<uint8_t>((cross * cross < r2 * uu[j]) & (dot > 0.0f) & near);
    }
  }
}

// q of the cells [c0, c1] of one row (offsets ux[c] and uy from the robot) from the range
// alone: p_d where ux^2 + uy^2 <= range^2, else 0.
inline void fill_row(float* __restrict q, const float* __restrict ux, float uy, int64_t c0,
                     int64_t c1, const SensingProblem& s) {
  const float uy2 = mul_r(uy, uy);
  int64_t c = c0;
#if defined(__AVX2__) && defined(__FMA__)
  const __m256 vy2 = _mm256_set1_ps(uy2), vr2 = _mm256_set1_ps(s.range2);
  const __m256 vprob = _mm256_set1_ps(s.prob), vdecay = _mm256_set1_ps(s.decay);
  const __m256 low = _mm256_set1_ps(kTinyLog), sign = _mm256_set1_ps(-0.0f);
  for (; c + 8 <= c1 + 1; c += 8) {
    const __m256 x = _mm256_loadu_ps(ux + c);
    __m256 xx = _mm256_mul_ps(x, x);
    ACTIVELOC_ROUNDED(xx);
    const __m256 uu = _mm256_add_ps(xx, vy2);
    __m256 v = vprob;
    if (s.has_decay) {  // prob * exp(-d / decay), 0 where exp is below float32's tiny
      const __m256 a = _mm256_div_ps(_mm256_xor_ps(_mm256_sqrt_ps(uu), sign), vdecay);
      const __m256 ea = _mm256_and_ps(exp8_from(a, kTinyLog), _mm256_cmp_ps(a, low, _CMP_GE_OQ));
      v = _mm256_mul_ps(vprob, ea);
    }
    if (s.has_range) v = _mm256_and_ps(v, _mm256_cmp_ps(uu, vr2, _CMP_LE_OQ));
    _mm256_storeu_ps(q + c, v);
  }
#endif
  for (; c <= c1; ++c) {
    const float uu = mul_r(ux[c], ux[c]) + uy2;
    float v = s.prob;
    if (s.has_decay) v = s.prob * exp_or_zero(-std::sqrt(uu) / s.decay);
    q[c] = (!s.has_range || uu <= s.range2) ? v : 0.0f;
  }
}

// One disc's shadow for a radius rho (the disc grown or shrunk), in offsets from the robot:
// the cone n1.u >= 0, n2.u >= 0 (the tangents), beyond the chord e.u >= k3, with the disc.
// Each half plane n.u >= k bounds a row's ux by (k - ny uy) / nx, kept as c - s uy (no
// division per row): from below where nx > 0, from above where nx < 0, and where nx = 0 it
// holds on the whole row or on none of it (k - ny uy <= 0 or not).
struct Shadow {
  struct Side {
    int kind;  // 1: ux >= c - s uy, -1: ux <= c - s uy, 0: the row holds iff k - ny uy <= 0
    double c, s, k, ny;
  } side[3];
  double cx, cy, rho2;
};

inline Shadow::Side make_side(double nx, double ny, double k) {
  if (nx > 0.0) return {1, k / nx, ny / nx, k, ny};
  if (nx < 0.0) return {-1, k / nx, ny / nx, k, ny};
  return {0, 0.0, 0.0, k, ny};
}

inline Shadow make_shadow(double wx, double wy, double d, double rho) {
  const double ex = wx / d, ey = wy / d, sa = rho / d;
  const double ca = std::sqrt(std::max(0.0, 1.0 - sa * sa));
  const double t1x = ex * ca - ey * sa, t1y = ex * sa + ey * ca;  // e turned by +alpha
  const double t2x = ex * ca + ey * sa, t2y = ey * ca - ex * sa;  // and by -alpha
  return {{make_side(t1y, -t1x, 0.0), make_side(-t2y, t2x, 0.0),
           make_side(ex, ey, (d * d - rho * rho) / d)},
          wx,
          wy,
          rho * rho};
}

// The shadow's interval [lo, hi] of ux on the row at offset uy; false where it has none.
inline bool shadow_row(const Shadow& s, double uy, double* lo, double* hi) {
  double a = -std::numeric_limits<double>::infinity(), b = -a;
  bool some = true;
  for (const Shadow::Side& h : s.side) {
    const double bound = h.c - h.s * uy;
    if (h.kind > 0)
      a = std::max(a, bound);
    else if (h.kind < 0)
      b = std::min(b, bound);
    else if (h.k - h.ny * uy > 0.0)
      some = false;
  }
  some = some && a <= b;
  const double dy = uy - s.cy, h2 = s.rho2 - dy * dy;
  if (h2 > 0.0) {  // the disc's chord on the row: the union with the cone's part is an interval
    const double h = std::sqrt(h2);
    a = some ? std::min(a, s.cx - h) : s.cx - h;
    b = some ? std::max(b, s.cx + h) : s.cx + h;
    some = true;
  }
  *lo = a;
  *hi = b;
  return some;
}

struct SensingScratch {
  std::vector<float> ux, plane;  // the plane is made here (in L2), then streamed out
  std::vector<int64_t> lo, hi;   // each row's columns within range (lo > hi: none)
};

inline SensingScratch& sensing_scratch(int64_t G) {
  thread_local SensingScratch s;
  if (s.ux.size() < static_cast<size_t>(G)) {
    s.ux.resize(G);
    s.lo.resize(G);
    s.hi.resize(G);
  }
  if (s.plane.size() < static_cast<size_t>(G * G)) s.plane.resize(G * G);
  return s;
}

// The columns of the cells whose centres' offsets x - robot lie in [a, b]: first and last
// (first > last: none), guessed from the cell size, then settled on the centres themselves.
struct Columns {
  const float* xs;
  double inv_cell, rx;
  int64_t G;
  void cols(double a, double b, int64_t* c0, int64_t* c1) const {
    const double lim = static_cast<double>(G);
    auto clamp = [&](double v, double lo) { return v > lim ? lim : (v >= lo ? v : lo); };
    int64_t f = static_cast<int64_t>(clamp(std::ceil((rx + a - xs[0]) * inv_cell), 0.0));
    int64_t l = static_cast<int64_t>(clamp(std::floor((rx + b - xs[0]) * inv_cell), -1.0));
    f = std::min(f, G);
    l = std::min(l, G - 1);
    while (f > 0 && xs[f - 1] - rx >= a) --f;
    while (f < G && xs[f] - rx < a) ++f;
    while (l < G - 1 && xs[l + 1] - rx <= b) ++l;
    while (l >= 0 && xs[l] - rx > b) --l;
    *c0 = f;
    *c1 = l;
  }
};

// The field of view's pieces on rows above (uy > 0) and below (uy < 0) the robot: along such a
// row ux = uy cot(theta), monotone in the bearing theta, so each piece of the arc of bearings
// within (0, pi) or (-pi, 0) is one interval of ux, uy times the cot of its ends.
struct FovPieces {
  int n = 0;
  double lo[2], hi[2];  // cot at the piece's ends, +-inf at the half plane's edges
};

inline FovPieces fov_pieces(double a, double b, bool above) {
  // the arc [a, b] within the bearings of the half plane, (0, pi) or (-pi, 0)
  FovPieces out;
  const double inf = std::numeric_limits<double>::infinity();
  const double h0 = above ? 0.0 : -kPi, h1 = above ? kPi : 0.0;
  if (b - a >= 2.0 * kPi) {  // the whole circle: the whole row
    out.n = 1;
    out.lo[0] = inf;
    out.hi[0] = -inf;
    return out;
  }
  for (int k = -2; k <= 2 && out.n < 2; ++k) {
    const double t0 = std::max(a + 2.0 * kPi * k, h0), t1 = std::min(b + 2.0 * kPi * k, h1);
    if (t0 >= t1) continue;
    // ux = uy cos / sin: decreasing in theta above (uy > 0), increasing below (uy < 0).
    // cot is +inf at the half plane's first edge (0+ above, -pi+ below), -inf at its last
    out.lo[out.n] = t0 == h0 ? inf : std::cos(t0) / std::sin(t0);
    out.hi[out.n] = t1 == h1 ? -inf : std::cos(t1) / std::sin(t1);
    ++out.n;
  }
  return out;
}

// The row's ux interval of a piece: uy * cot at its ends, in increasing order.
inline void piece_interval(const FovPieces& p, int i, double uy, double* a, double* b) {
  const double u = uy * p.lo[i], v = uy * p.hi[i];
  *a = std::min(u, v);
  *b = std::max(u, v);
}

inline void hide_shadows(const SensingProblem& s, const SensingEnv& e, SensingScratch& w,
                         const Columns& cols, const Columns& rows);

inline void detection_env(const SensingProblem& s, const SensingEnv& e) {
  const int64_t G = s.G;
  SensingScratch& w = sensing_scratch(G);
  const float rx = e.robot[0], ry = e.robot[1];
  const float* xs = s.xs;
  float* ux = w.ux.data();
  float* plane = w.plane.data();
  for (int64_t c = 0; c < G; ++c) ux[c] = xs[c] - rx;
  const double cell = G > 1 ? (static_cast<double>(xs[G - 1]) - xs[0]) / (G - 1) : 1.0;
  const Columns cols{xs, 1.0 / cell, rx, G};
  const Columns rows{xs, 1.0 / cell, ry, G};
  // the fov's pieces for the grown (outer) and shrunk (inner) arcs, above and below the robot
  const bool fov = s.has_fov;
  const double h = e.heading;
  FovPieces outer[2], inner[2];
  if (fov) {
    for (int up = 0; up < 2; ++up) {
      outer[up] = fov_pieces(h - s.half_fov - kFovMargin, h + s.half_fov + kFovMargin, up);
      if (s.half_fov > kFovMargin)
        inner[up] = fov_pieces(h - s.half_fov + kFovMargin, h + s.half_fov - kFovMargin, up);
    }
  }
  auto fov_test = [&](float* q, float uy, int64_t c0, int64_t c1) {
    for (int64_t c = c0; c <= c1; ++c)
      if (q[c] != 0.0f && !fov_seen(ux[c], uy, e.heading, s.half_fov_f)) q[c] = 0.0f;
  };
  for (int64_t r = 0; r < G; ++r) {
    float* q = plane + r * G;
    const float uy = xs[r] - ry;
    int64_t c0 = 0, c1 = G - 1;
    if (s.has_range) {
      // float32 rounding moves the edge by less than 3e-7 (range + 1)^2 in ux^2 + uy^2
      const double dy = uy, slack = 1e-6 * (s.range + 1.0) * (s.range + 1.0);
      const double h2 = s.range * s.range - dy * dy + slack;
      if (h2 < 0.0) {
        c0 = 0;
        c1 = -1;
      } else {
        const double half = std::sqrt(h2);
        cols.cols(-half, half, &c0, &c1);
      }
    }
    if (c0 > c1) {
      std::fill(q, q + G, 0.0f);
      w.lo[r] = 0;
      w.hi[r] = -1;
      continue;
    }
    std::fill(q, q + c0, 0.0f);
    std::fill(q + c1 + 1, q + G, 0.0f);
    fill_row(q, ux, uy, c0, c1, s);
    if (fov) {
      if (uy == 0.0f) {
        fov_test(q, uy, c0, c1);
      } else {
        const int up = uy > 0.0f ? 1 : 0;
        const FovPieces& po = outer[up];
        const FovPieces& pi = inner[up];
        // the columns of the grown arc's pieces (sorted), 0 elsewhere
        int64_t oa[2], ob[2];
        for (int i = 0; i < po.n; ++i) {
          double a, b;
          piece_interval(po, i, uy, &a, &b);
          cols.cols(a, b, &oa[i], &ob[i]);
        }
        if (po.n == 2 && oa[1] < oa[0]) {
          std::swap(oa[0], oa[1]);
          std::swap(ob[0], ob[1]);
        }
        int64_t ia[2], ib[2];
        for (int i = 0; i < pi.n; ++i) {
          double a, b;
          piece_interval(pi, i, uy, &a, &b);
          cols.cols(a, b, &ia[i], &ib[i]);
        }
        if (pi.n == 2 && ia[1] < ia[0]) {
          std::swap(ia[0], ia[1]);
          std::swap(ib[0], ib[1]);
        }
        int64_t c = c0;
        for (int i = 0; i < po.n; ++i) {  // 0 between the grown pieces
          const int64_t stop = std::min(oa[i] - 1, c1);
          if (stop >= c) std::fill(q + c, q + stop + 1, 0.0f);
          c = std::max(c, ob[i] + 1);
        }
        if (c <= c1) std::fill(q + c, q + c1 + 1, 0.0f);
        for (int i = 0; i < po.n; ++i) {  // the formula on the grown pieces less the shrunk ones
          int64_t from = std::max(oa[i], c0);
          const int64_t to = std::min(ob[i], c1);
          for (int j = 0; j < pi.n && from <= to; ++j) {
            if (ib[j] < from || ia[j] > to || ia[j] > ib[j]) continue;
            fov_test(q, uy, from, std::min(ia[j] - 1, to));
            from = std::max(from, ib[j] + 1);
          }
          if (from <= to) fov_test(q, uy, from, to);
        }
      }
    }
    w.lo[r] = c0;
    w.hi[r] = c1;
  }
  if (s.los) hide_shadows(s, e, w, cols, rows);
  stream_shift(e.out, plane, 0.0f, G * G);  // x - 0 is x: a copy that fetches no lines of out
}

// Each disc's shadow zeroed in the plane (see detection_env).
inline void hide_shadows(const SensingProblem& s, const SensingEnv& e, SensingScratch& w,
                         const Columns& cols, const Columns& rows) {
  const int64_t G = s.G;
  const float rx = e.robot[0], ry = e.robot[1];
  const float* xs = s.xs;
  const float* ux = w.ux.data();
  float* plane = w.plane.data();
  const double inf = std::numeric_limits<double>::infinity();
  // The scale of the float32 offsets: their rounding is below 1.2e-7 of it.
  const double x0 = xs[0], x1 = xs[G - 1], px = rx, py = ry;
  const double scale = std::abs(px) + std::abs(py) + std::max(std::abs(x0), std::abs(x1));
  // Out of reach: beyond the farthest cell centre, or beyond the range.
  const double far_x = std::max(std::abs(x0 - px), std::abs(x1 - px));
  const double far_y = std::max(std::abs(x0 - py), std::abs(x1 - py));
  double reach = std::sqrt(far_x * far_x + far_y * far_y) * (1.0 + 1e-6) + 1e-6;
  if (s.has_range) reach = std::min(reach, s.range * (1.0 + 1e-6) + 1e-6);
  for (int64_t k = 0; k < s.K; ++k) {
    const float* dk = e.discs + 3 * k;
    const float rad = dk[2];
    if (!(rad > 0.0f)) continue;  // padding (or nothing)
    const float wxf = dk[0] - rx, wyf = dk[1] - ry, r2f = mul_r(rad, rad);
    auto test = [&](float* q, float uy, int64_t a, int64_t b) {
      const float uy2 = mul_r(uy, uy);
      for (int64_t c = a; c <= b; ++c)
        if (q[c] != 0.0f && los_blocked(ux[c], uy, mul_r(ux[c], ux[c]) + uy2, wxf, wyf, r2f))
          q[c] = 0.0f;
    };
    const double wx = static_cast<double>(dk[0]) - rx, wy = static_cast<double>(dk[1]) - ry;
    const double d = std::sqrt(wx * wx + wy * wy);
    const double eps = 4e-6 * (scale + std::abs(static_cast<double>(dk[0])) +
                               std::abs(static_cast<double>(dk[1])) + rad + 1.0);
    const double gap = d - rad;
    if (gap > reach + eps) continue;  // all it hides is out of reach
    const double grow = std::min(eps, gap / 3.0);
    if (!(grow >= eps / 20.0)) {  // the robot (nearly) on the disc: the formula everywhere
      for (int64_t r = 0; r < G; ++r)
        if (w.lo[r] <= w.hi[r]) test(plane + r * G, xs[r] - ry, w.lo[r], w.hi[r]);
      continue;
    }
    const Shadow out = make_shadow(wx, wy, d, rad + grow);
    const bool has_in = rad > eps;
    const Shadow in = has_in ? make_shadow(wx, wy, d, rad - eps) : out;
    // The grown shadow's rows within reach: the cone's sector between distances gap and reach,
    // its y from the sines of the edges' bearings (th +- alpha, e = (cos th, sin th)) and,
    // where the cone holds the direction straight up or down, +-the distance.
    const double ex = wx / d, ey = wy / d, sa = std::min(1.0, (rad + grow) / d);
    const double ca = std::sqrt(std::max(0.0, 1.0 - sa * sa));
    const double s_hi = ey * ca + ex * sa, s_lo = ey * ca - ex * sa;
    double ylo = inf, yhi = -inf;
    for (const double t : {gap - grow, reach}) {
      ylo = std::min({ylo, t * s_hi, t * s_lo});
      yhi = std::max({yhi, t * s_hi, t * s_lo});
      if (ey >= ca) yhi = std::max(yhi, t);
      if (-ey >= ca) ylo = std::min(ylo, -t);
    }
    int64_t r0, r1;
    rows.cols(ylo - eps, yhi + eps, &r0, &r1);
    for (int64_t r = r0; r <= r1; ++r) {
      if (w.lo[r] > w.hi[r]) continue;
      const float uy = xs[r] - ry;
      double a, b;
      if (!shadow_row(out, uy, &a, &b)) continue;
      if (b < xs[w.lo[r]] - px || a > xs[w.hi[r]] - px) continue;  // misses the row's window
      int64_t o0, o1;
      cols.cols(a, b, &o0, &o1);
      o0 = std::max(o0, w.lo[r]);
      o1 = std::min(o1, w.hi[r]);
      if (o0 > o1) continue;
      float* q = plane + r * G;
      int64_t i0 = 1, i1 = 0;
      if (has_in && shadow_row(in, uy, &a, &b)) {
        cols.cols(a, b, &i0, &i1);
        i0 = std::max(i0, o0);
        i1 = std::min(i1, o1);
      }
      if (i0 > i1) {
        test(q, uy, o0, o1);
        continue;
      }
      std::fill(q + i0, q + i1 + 1, 0.0f);
      test(q, uy, o0, i0 - 1);
      test(q, uy, i1 + 1, o1);
    }
  }
}

}  // namespace activeloc
