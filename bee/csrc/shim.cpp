// The few libtorch calls that tch does not wrap. Each takes tch's tensor handles (`at::Tensor*`),
// catches every C++ exception and reports it as a message, so nothing unwinds into Rust.

#include <ATen/core/Tensor.h>
#include <ATen/ops/_fused_adam.h>

#include <cstdio>
#include <exception>
#include <vector>

namespace {
std::vector<at::Tensor> gather(at::Tensor **ts, int n) {
  std::vector<at::Tensor> out;
  out.reserve(n);
  for (int i = 0; i < n; i++) out.push_back(*ts[i]);
  return out;
}
}  // namespace

extern "C" {

// One step of torch.optim.Adam(fused=True) over `n` parameters: each `steps[i]` (a float scalar
// tensor) is incremented, then one fused kernel per device and dtype updates the parameters and
// both moment estimates in a single pass. Returns 0, or -1 with the reason in `err`.
int beed_fused_adam(at::Tensor **params, at::Tensor **grads, at::Tensor **exp_avgs,
                    at::Tensor **exp_avg_sqs, at::Tensor **steps, int n, double lr, double beta1,
                    double beta2, double eps, char *err, int err_len) {
  try {
    auto st = gather(steps, n);
    for (auto &s : st) s.add_(1);
    at::_fused_adam_(gather(params, n), gather(grads, n), gather(exp_avgs, n),
                     gather(exp_avg_sqs, n), {}, st, lr, beta1, beta2, /*weight_decay=*/0.0, eps,
                     /*amsgrad=*/false, /*maximize=*/false);
    return 0;
  } catch (const std::exception &e) {
    std::snprintf(err, err_len, "%s", e.what());
    return -1;
  }
}
}
