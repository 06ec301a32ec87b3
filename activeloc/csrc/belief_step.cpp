// The torch op activeloc::measure: checks its tensors, then runs activeloc::measure_env (the
// arithmetic, in belief_kernel.h) over the envs of the batch on torch's intra-op threads.

#include <ATen/Parallel.h>
#include <ATen/core/Tensor.h>
#include <c10/util/Exception.h>
#include <torch/library.h>

#include "belief_kernel.h"

namespace {


void check_float(const at::Tensor& t, const char* name, std::initializer_list<int64_t> shape) {
  TORCH_CHECK(t.device().is_cpu(), "activeloc::measure: ", name, " must be a CPU tensor, got ",
              t.device());
  TORCH_CHECK(t.scalar_type() == at::kFloat, "activeloc::measure: ", name,
              " must be float32, got ", t.scalar_type());
  TORCH_CHECK(t.is_contiguous(), "activeloc::measure: ", name, " must be contiguous");
  TORCH_CHECK(t.sizes().equals(shape), "activeloc::measure: ", name, " must have shape ",
              c10::IntArrayRef(shape), ", got ", t.sizes());
}

// log_belief, out: (n, m, G, G); robot: (n, 2); centres: (G,); z: (n, m); cells: (n, m, 2) int64
// (row, col); image_mean: (n,) float32 and stats: (n, m, 6) float32 (mean x, mean y, std x,
// std y, correlation, entropy of each target's belief), each empty when not wanted.
void measure(const at::Tensor& log_belief, const at::Tensor& robot, const at::Tensor& centres,
             const at::Tensor& z, double scale, int64_t field_kind, bool periodic,
             const at::Tensor& out, const at::Tensor& cells, const at::Tensor& image_mean,
             const at::Tensor& stats) {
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
  const float* lb = log_belief.const_data_ptr<float>();
  float* o = out.mutable_data_ptr<float>();
  TORCH_CHECK(o + n * m * G * G <= lb || lb + n * m * G * G <= o,
              "activeloc::measure: out must not overlap log_belief");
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
                                       need_stats ? sp + 6 * b * m : nullptr});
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

}  // namespace

TORCH_LIBRARY(activeloc, lib) {
  lib.def(
      "measure(Tensor log_belief, Tensor robot, Tensor centres, Tensor z, float scale, "
      "int field_kind, bool periodic, Tensor(a!) out, Tensor(b!) cells, Tensor(c!) image_mean, "
      "Tensor(d!) stats) -> ()");
  lib.def("predict(Tensor log_belief, Tensor kernel, Tensor(a!) out) -> ()");
}

TORCH_LIBRARY_IMPL(activeloc, CPU, lib) {
  lib.impl("measure", &measure);
  lib.impl("predict", &predict);
}
