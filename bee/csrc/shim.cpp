// The few libtorch calls that tch does not wrap. Each takes tch's tensor handles (`at::Tensor*`),
// catches every C++ exception and reports it as a message, so nothing unwinds into Rust.

#include <ATen/Parallel.h>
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
// csrc/lstm.cpp
void beed_lstm_rows_f32(const float *gates, const float *c, float *h, float *c2, int64_t r0,
                        int64_t r1, int64_t H);
void beed_lstm_rows_bf16(const uint16_t *gates, const float *c, uint16_t *h, float *c2,
                         int64_t r0, int64_t r1, int64_t H);

// The LSTM cell's pointwise half on libtorch's intra-op threads: gates [..., 4H] (fp32 or bf16,
// contiguous) and cell state c [..., H] (fp32) give h [..., H] (the gates' dtype) and c2 [..., H]
// (fp32), both preallocated and contiguous. Returns 0, or -1 with the reason in `err`.
int beed_lstm_cell(at::Tensor *gates, at::Tensor *c, at::Tensor *h, at::Tensor *c2, char *err,
                   int err_len) {
  try {
    const int64_t H = c->size(-1);
    const int64_t rows = c->numel() / H;
    TORCH_CHECK(gates->is_contiguous() && c->is_contiguous() && h->is_contiguous() &&
                    c2->is_contiguous(),
                "lstm_cell: every tensor must be contiguous");
    TORCH_CHECK(gates->size(-1) == 4 * H && gates->numel() == 4 * c->numel() &&
                    h->numel() == c->numel() && c2->numel() == c->numel(),
                "lstm_cell: gates must be [..., 4H] and the states [..., H]");
    TORCH_CHECK(c->scalar_type() == at::kFloat && c2->scalar_type() == at::kFloat &&
                    h->scalar_type() == gates->scalar_type() && gates->device().is_cpu(),
                "lstm_cell: CPU tensors, fp32 cell state, h in the gates' dtype");
    const bool bf16 = gates->scalar_type() == at::kBFloat16;
    TORCH_CHECK(bf16 || gates->scalar_type() == at::kFloat, "lstm_cell: fp32 or bf16 gates");
    const float *cp = c->const_data_ptr<float>();
    float *c2p = c2->mutable_data_ptr<float>();
    // ~16 rows of 128 per task keeps a task above the cost of waking a thread.
    at::parallel_for(0, rows, 16, [&](int64_t r0, int64_t r1) {
      if (bf16) {
        beed_lstm_rows_bf16(static_cast<const uint16_t *>(gates->const_data_ptr()), cp,
                            static_cast<uint16_t *>(h->mutable_data_ptr()), c2p, r0, r1, H);
      } else {
        beed_lstm_rows_f32(gates->const_data_ptr<float>(), cp, h->mutable_data_ptr<float>(),
                           c2p, r0, r1, H);
      }
    });
    return 0;
  } catch (const std::exception &e) {
    std::snprintf(err, err_len, "%s", e.what());
    return -1;
  }
}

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
