// The torch ops activeloc::measure, activeloc::predict and activeloc::detection: each checks
// its tensors, then runs the arithmetic of belief_kernel.h (measure_env, predict_plane,
// detection_env) over the envs of the batch on torch's intra-op threads.

#include <ATen/Parallel.h>
#include <ATen/core/Tensor.h>
#include <c10/util/Exception.h>
#include <torch/library.h>

#include "belief_kernel.h"

namespace {


void check_tensor(const at::Tensor& t, const char* op, const char* name, at::ScalarType dtype,
                  const char* dtype_name, c10::IntArrayRef shape) {
  TORCH_CHECK(t.device().is_cpu(), op, ": ", name, " must be a CPU tensor, got ", t.device());
  TORCH_CHECK(t.scalar_type() == dtype, op, ": ", name, " must be ", dtype_name, ", got ",
              t.scalar_type());
  TORCH_CHECK(t.is_contiguous(), op, ": ", name, " must be contiguous");
  TORCH_CHECK(t.sizes().equals(shape), op, ": ", name, " must have shape ", shape, ", got ",
              t.sizes());
}

void check_float(const at::Tensor& t, const char* name, std::initializer_list<int64_t> shape,
                 const char* op = "activeloc::measure") {
  check_tensor(t, op, name, at::kFloat, "float32", c10::IntArrayRef(shape));
}

// log_belief, out: (n, m, G, G); robot: (n, 2); centres: (G,); z: (n, m); cells: (n, m, 2) int64
// (row, col); image_mean: (n,) float32 and stats: (n, m, 6) float32 (mean x, mean y, std x,
// std y, correlation, entropy of each target's belief), each empty when not wanted; detected
// (n, m) bool and detection (n, G, G) float32 (each cell's detection probability q), both or
// neither: the update with detections and misses; centroid (n, m, 2) float32, when given: the
// mean (row, col) of each target's maximal cells (its argmax cell where that is unique).
void measure(const at::Tensor& log_belief, const at::Tensor& robot, const at::Tensor& centres,
             const at::Tensor& z, double scale, int64_t field_kind, bool periodic,
             const at::Tensor& out, const at::Tensor& cells, const at::Tensor& image_mean,
             const at::Tensor& stats, const std::optional<at::Tensor>& detected,
             const std::optional<at::Tensor>& detection,
             const std::optional<at::Tensor>& centroid) {
  TORCH_CHECK(log_belief.dim() == 4 && log_belief.size(2) == log_belief.size(3),
              "activeloc::measure: log_belief must be (n, m, G, G), got ", log_belief.sizes());
  const int64_t n = log_belief.size(0), m = log_belief.size(1), G = log_belief.size(2);
  TORCH_CHECK(m >= 1 && G >= 1, "activeloc::measure: m and G must be >= 1, got ",
              log_belief.sizes());
  TORCH_CHECK(field_kind == 1 || field_kind == 2,
              "activeloc::measure: field_kind must be 1 (bearing) or 2 (range), got ",
              field_kind);
  TORCH_CHECK(std::isfinite(scale) && scale < 0,
              "activeloc::measure: scale (-1 / (2 sigma^2)) must be finite and < 0, got ", scale);
  check_float(log_belief, "log_belief", {n, m, G, G});
  check_float(out, "out", {n, m, G, G});
  check_float(robot, "robot", {n, 2});
  check_float(centres, "centres", {G});
  check_float(z, "z", {n, m});
  TORCH_CHECK(cells.device().is_cpu() && cells.scalar_type() == at::kLong &&
                  cells.is_contiguous() && cells.sizes().equals({n, m, 2}),
              "activeloc::measure: cells must be a contiguous int64 CPU tensor of shape ",
              c10::IntArrayRef({n, m, 2}), ", got ", cells.scalar_type(), " ", cells.sizes());
  const bool need_image = image_mean.numel() > 0;
  if (need_image) check_float(image_mean, "image_mean", {n});
  const bool need_stats = stats.numel() > 0;
  if (need_stats) check_float(stats, "stats", {n, m, 6});
  TORCH_CHECK(detected.has_value() == detection.has_value(),
              "activeloc::measure: detected and detection come together (one was given alone)");
  const bool sensing = detected.has_value();
  if (sensing) {
    check_tensor(*detected, "activeloc::measure", "detected", at::kBool, "bool", {n, m});
    check_float(*detection, "detection", {n, G, G});
  }
  if (centroid.has_value()) check_float(*centroid, "centroid", {n, m, 2});
  float* ce = centroid.has_value() ? centroid->mutable_data_ptr<float>() : nullptr;
  const float* lb = log_belief.const_data_ptr<float>();
  float* o = out.mutable_data_ptr<float>();
  TORCH_CHECK(o + n * m * G * G <= lb || lb + n * m * G * G <= o,
              "activeloc::measure: out must not overlap log_belief");
  const bool* dp = sensing ? detected->const_data_ptr<bool>() : nullptr;
  const float* qp = sensing ? detection->const_data_ptr<float>() : nullptr;
  if (sensing) {
    TORCH_CHECK(o + n * m * G * G <= qp || qp + n * G * G <= o,
                "activeloc::measure: out must not overlap detection");
  }
  const float* rb = robot.const_data_ptr<float>();
  const float* xs = centres.const_data_ptr<float>();
  const float* zp = z.const_data_ptr<float>();
  int64_t* cp = cells.mutable_data_ptr<int64_t>();
  float* ip = need_image ? image_mean.mutable_data_ptr<float>() : nullptr;
  float* sp = need_stats ? stats.mutable_data_ptr<float>() : nullptr;
  const int64_t C = G * G;
  const activeloc::Problem problem{xs, m, G, static_cast<float>(scale), field_kind, periodic};
  at::parallel_for(0, n, 1, [&](int64_t b0, int64_t b1) {
    for (int64_t b = b0; b < b1; ++b)
      activeloc::measure_env(problem, {lb + b * m * C, rb + 2 * b, zp + b * m, o + b * m * C,
                                       cp + 2 * b * m, need_image ? ip + b : nullptr,
                                       need_stats ? sp + 6 * b * m : nullptr,
                                       sensing ? dp + b * m : nullptr,
                                       sensing ? qp + b * C : nullptr,
                                       ce != nullptr ? ce + 2 * b * m : nullptr});
    activeloc::stream_fence();
  });
}

// log_belief, out: (n, G, G), one plane each; kernel: (2 r + 1,) float32 with r < G.
void predict(const at::Tensor& log_belief, const at::Tensor& kernel, const at::Tensor& out) {
  TORCH_CHECK(log_belief.dim() == 3 && log_belief.size(1) == log_belief.size(2),
              "activeloc::predict: log_belief must be (n, G, G), got ", log_belief.sizes());
  const int64_t n = log_belief.size(0), G = log_belief.size(1);
  check_float(log_belief, "log_belief", {n, G, G});
  check_float(out, "out", {n, G, G});
  TORCH_CHECK(kernel.dim() == 1 && kernel.size(0) % 2 == 1,
              "activeloc::predict: kernel must be 1-D with an odd number of taps, got ",
              kernel.sizes());
  const int64_t r = kernel.size(0) / 2;
  TORCH_CHECK(r < G, "activeloc::predict: the kernel's radius (", r, ") must be below G (", G,
              ")");
  check_float(kernel, "kernel", {2 * r + 1});
  const float* lb = log_belief.const_data_ptr<float>();
  float* o = out.mutable_data_ptr<float>();
  TORCH_CHECK(o + n * G * G <= lb || lb + n * G * G <= o,
              "activeloc::predict: out must not overlap log_belief");
  const float* k = kernel.const_data_ptr<float>();
  at::parallel_for(0, n, 1, [&](int64_t b0, int64_t b1) {
    for (int64_t b = b0; b < b1; ++b) activeloc::predict_plane(lb + b * G * G, o + b * G * G, k, r, G);
    activeloc::stream_fence();
  });
}

// robot: (n, 2); heading: (n,); discs: (n, K, 3) (x, y, radius; radius 0: none), K may be 0;
// centres: (G,); out: (n, G, G), each cell's detection probability. max_range > 0, fov in
// (0, 2 pi] and decay > 0 where given, prob in [0, 1].
void detection(const at::Tensor& robot, const at::Tensor& heading, const at::Tensor& discs,
               const at::Tensor& centres, std::optional<double> max_range,
               std::optional<double> fov, bool line_of_sight, double prob,
               std::optional<double> decay, const at::Tensor& out) {
  constexpr const char* op = "activeloc::detection";
  TORCH_CHECK(robot.dim() == 2, op, ": robot must be (n, 2), got ", robot.sizes());
  TORCH_CHECK(discs.dim() == 3, op, ": discs must be (n, K, 3), got ", discs.sizes());
  TORCH_CHECK(centres.dim() == 1 && centres.size(0) >= 1, op,
              ": centres must be (G,) with G >= 1, got ", centres.sizes());
  const int64_t n = robot.size(0), K = discs.size(1), G = centres.size(0);
  check_float(robot, "robot", {n, 2}, op);
  check_float(heading, "heading", {n}, op);
  check_float(discs, "discs", {n, K, 3}, op);
  check_float(centres, "centres", {G}, op);
  check_float(out, "out", {n, G, G}, op);
  TORCH_CHECK(!max_range || (std::isfinite(*max_range) && *max_range > 0), op,
              ": max_range must be finite and > 0, got ", *max_range);
  TORCH_CHECK(!fov || (*fov > 0 && *fov <= 2 * activeloc::kPi), op,
              ": fov must be in (0, 2 pi], got ", *fov);
  TORCH_CHECK(prob >= 0 && prob <= 1, op, ": prob must be in [0, 1], got ", prob);
  TORCH_CHECK(!decay || (std::isfinite(*decay) && *decay > 0), op,
              ": decay must be finite and > 0, got ", *decay);
  float* o = out.mutable_data_ptr<float>();
  for (const at::Tensor* t : {&robot, &heading, &discs, &centres}) {
    const float* p = t->const_data_ptr<float>();
    TORCH_CHECK(t->numel() == 0 || o + n * G * G <= p || p + t->numel() <= o, op,
                ": out must not overlap the inputs");
  }
  activeloc::SensingProblem s{};
  s.xs = centres.const_data_ptr<float>();
  s.G = G;
  s.K = K;
  s.has_range = max_range.has_value();
  s.range = s.has_range ? *max_range : 0.0;
  s.range2 = static_cast<float>(s.range * s.range);
  s.has_fov = fov.has_value() && *fov < 2 * activeloc::kPi;  // as torch: a full circle sees all
  s.half_fov_f = static_cast<float>(s.has_fov ? 0.5 * *fov : 0.0);
  s.half_fov = s.half_fov_f;
  s.los = line_of_sight && K > 0;
  s.prob = static_cast<float>(prob);
  s.has_decay = decay.has_value();
  s.decay = static_cast<float>(s.has_decay ? *decay : 1.0);
  const float* rb = robot.const_data_ptr<float>();
  const float* hp = heading.const_data_ptr<float>();
  const float* dp = discs.const_data_ptr<float>();
  at::parallel_for(0, n, 1, [&](int64_t b0, int64_t b1) {
    for (int64_t b = b0; b < b1; ++b)
      activeloc::detection_env(s, {rb + 2 * b, hp[b], dp + 3 * K * b, o + b * G * G});
    activeloc::stream_fence();
  });
}

// robot: (n, 2); points: (n, P, 2); discs: (n, K, 3) (radius 0: none), K may be 0; out: (n, P)
// bool, whether the segment from each robot to each of its points crosses one of its discs.
void segment_blocked(const at::Tensor& robot, const at::Tensor& points, const at::Tensor& discs,
                     const at::Tensor& out) {
  constexpr const char* op = "activeloc::segment_blocked";
  TORCH_CHECK(robot.dim() == 2, op, ": robot must be (n, 2), got ", robot.sizes());
  TORCH_CHECK(points.dim() == 3, op, ": points must be (n, P, 2), got ", points.sizes());
  TORCH_CHECK(discs.dim() == 3, op, ": discs must be (n, K, 3), got ", discs.sizes());
  const int64_t n = robot.size(0), P = points.size(1), K = discs.size(1);
  check_float(robot, "robot", {n, 2}, op);
  check_float(points, "points", {n, P, 2}, op);
  check_float(discs, "discs", {n, K, 3}, op);
  check_tensor(out, op, "out", at::kBool, "bool", {n, P});
  const float* rb = robot.const_data_ptr<float>();
  const float* pp = points.const_data_ptr<float>();
  const float* dp = discs.const_data_ptr<float>();
  uint8_t* o = reinterpret_cast<uint8_t*>(out.mutable_data_ptr<bool>());
  at::parallel_for(0, n, 1, [&](int64_t b0, int64_t b1) {
    std::vector<float> scratch(3 * static_cast<size_t>(P));
    for (int64_t b = b0; b < b1; ++b)
      activeloc::segment_blocked_item(rb + 2 * b, pp + 2 * P * b, P, dp + 3 * K * b, K,
                                      scratch.data(), scratch.data() + P,
                                      scratch.data() + 2 * P, o + P * b);
  });
}

}  // namespace

TORCH_LIBRARY(activeloc, lib) {
  lib.def(
      "measure(Tensor log_belief, Tensor robot, Tensor centres, Tensor z, float scale, "
      "int field_kind, bool periodic, Tensor(a!) out, Tensor(b!) cells, Tensor(c!) image_mean, "
      "Tensor(d!) stats, Tensor? detected=None, Tensor? detection=None, "
      "Tensor(e!)? centroid=None) -> ()");
  lib.def("predict(Tensor log_belief, Tensor kernel, Tensor(a!) out) -> ()");
  lib.def(
      "detection(Tensor robot, Tensor heading, Tensor discs, Tensor centres, float? max_range, "
      "float? fov, bool line_of_sight, float prob, float? decay, Tensor(a!) out) -> ()");
  lib.def("segment_blocked(Tensor robot, Tensor points, Tensor discs, Tensor(a!) out) -> ()");
}

TORCH_LIBRARY_IMPL(activeloc, CPU, lib) {
  lib.impl("measure", &measure);
  lib.impl("predict", &predict);
  lib.impl("segment_blocked", &segment_blocked);
  lib.impl("detection", &detection);
}
