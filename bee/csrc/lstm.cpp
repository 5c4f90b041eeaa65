// The LSTM cell's pointwise half for planning rollouts, in one pass over the gates: eager ATen
// spends ~9 kernels (sigmoid, tanh, products), each allocating and sweeping a buffer, on what is
// a few transcendental functions per element. This file has no ATen in it, so that it alone is
// built with -ffast-math: then GCC vectorises tanhf through glibc's libmvec (AVX-512 or AVX2
// clones chosen at load time). Every sigmoid is written as 0.5 + 0.5·tanh(x/2), which is exact
// algebra and bounded, so fast-math's finite-only assumption holds for any input.

#include <cmath>
#include <cstdint>
#include <cstring>

namespace {

inline float bf16_to_f32(uint16_t b) {
  uint32_t u = static_cast<uint32_t>(b) << 16;
  float f;
  std::memcpy(&f, &u, 4);
  return f;
}

// Round to nearest even, as at::BFloat16 does (no NaN can reach here: the inputs are finite
// and tanh is bounded).
inline uint16_t f32_to_bf16(float f) {
  uint32_t u;
  std::memcpy(&u, &f, 4);
  u += 0x7fffu + ((u >> 16) & 1u);
  return static_cast<uint16_t>(u >> 16);
}

inline float load(const float *p, int64_t j) { return p[j]; }
inline float load(const uint16_t *p, int64_t j) { return bf16_to_f32(p[j]); }
inline void store(float *p, int64_t j, float v) { p[j] = v; }
inline void store(uint16_t *p, int64_t j, float v) { p[j] = f32_to_bf16(v); }

inline float sigmoid(float x) { return 0.5f + 0.5f * std::tanh(0.5f * x); }

// Rows [r0, r1) of gates [R, 4H] (chunks i, f, g, o, PyTorch's order), cell state c [R, H]:
// c' = σ(f)·c + σ(i)·tanh(g), h' = σ(o)·tanh(c').
template <typename G>
inline __attribute__((always_inline)) void rows(
    const G *gates, const float *c, G *h, float *c2, int64_t r0, int64_t r1, int64_t H) {
  for (int64_t r = r0; r < r1; r++) {
    const G *g = gates + r * 4 * H;
    const float *cr = c + r * H;
    G *hr = h + r * H;
    float *c2r = c2 + r * H;
#pragma omp simd
    for (int64_t j = 0; j < H; j++) {
      float cc = sigmoid(load(g + H, j)) * cr[j] +
                 sigmoid(load(g, j)) * std::tanh(load(g + 2 * H, j));
      c2r[j] = cc;
      store(hr, j, sigmoid(load(g + 3 * H, j)) * std::tanh(cc));
    }
  }
}

}  // namespace

extern "C" {

// fp32 gates and hidden state. The clones put the inlined loop through each instruction set.
__attribute__((target_clones("avx512f", "avx2", "default"))) void beed_lstm_rows_f32(const float *gates, const float *c, float *h, float *c2, int64_t r0,
                        int64_t r1, int64_t H) {
  rows(gates, c, h, c2, r0, r1, H);
}

// bf16 gates and hidden state (raw bit patterns), fp32 cell state.
__attribute__((target_clones("avx512f", "avx2", "default"))) void beed_lstm_rows_bf16(const uint16_t *gates, const float *c, uint16_t *h, float *c2,
                         int64_t r0, int64_t r1, int64_t H) {
  rows(gates, c, h, c2, r0, r1, H);
}
}
