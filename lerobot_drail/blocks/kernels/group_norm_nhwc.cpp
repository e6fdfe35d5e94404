#include <torch/extension.h>
#include <ATen/Parallel.h>
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <vector>

// The loops below run over the flat (HW * C) array in rows of L = C * m floats: L a multiple of
// 16 and at least kMinRow when HW allows, so that the compiler vectorises them and each row's
// loop setup (alias checks, remainder) is paid over many elements; partial sums are float over
// at most kChunk rows, then added in double. (With rows of only 16 floats, the U-Net's 4-16-channel
// GroupNorms would pay that setup every 16 elements.)
constexpr int64_t kChunk = 64;
constexpr int64_t kMinRow = 256;

static int64_t row_len(int64_t HW, int64_t C) {
  int64_t m = 1;
  while (((C * m) % 16 != 0 || C * m < kMinRow) && HW % (m * 2) == 0 && m < kMinRow) m *= 2;
  return C * m;
}

// s1[k] += sum over pixels of u[., k]; s2[k] += sum of u * v (product) or u * u.
static void channel_sums(const float* u, const float* v, int64_t HW, int64_t C, double* s1, double* s2,
                         bool product) {
  const int64_t L = row_len(HW, C), rows = HW * C / L;
  std::vector<float> a1(L), a2(L);
  for (int64_t r0 = 0; r0 < rows; r0 += kChunk) {
    const int64_t r1 = std::min(rows, r0 + kChunk);
    std::fill(a1.begin(), a1.end(), 0.0f);
    std::fill(a2.begin(), a2.end(), 0.0f);
    float* __restrict__ p1 = a1.data();
    float* __restrict__ p2 = a2.data();
    for (int64_t r = r0; r < r1; ++r) {
      const float* __restrict__ ur = u + r * L;
      const float* __restrict__ vr = (product ? v : u) + r * L;
      for (int64_t j = 0; j < L; ++j) {
        p1[j] += ur[j];
        p2[j] += ur[j] * vr[j];
      }
    }
    for (int64_t j = 0; j < L; ++j) {
      s1[j % C] += a1[j];
      s2[j % C] += a2[j];
    }
  }
}

// out = u * a[k] + c[k] (v == nullptr) or u * a[k] + v * b[k] + c[k], k the channel.
static void affine(const float* u, const float* v, float* out, int64_t HW, int64_t C, const float* a,
                   const float* b, const float* c) {
  const int64_t L = row_len(HW, C), rows = HW * C / L;
  std::vector<float> at(L), bt(L), ct(L);
  for (int64_t j = 0; j < L; ++j) { at[j] = a[j % C]; bt[j] = b ? b[j % C] : 0.0f; ct[j] = c[j % C]; }
  const float* __restrict__ pa = at.data();
  const float* __restrict__ pb = bt.data();
  const float* __restrict__ pc = ct.data();
  for (int64_t r = 0; r < rows; ++r) {
    const float* __restrict__ ur = u + r * L;
    float* __restrict__ o = out + r * L;
    if (v) {
      const float* __restrict__ vr = v + r * L;
      for (int64_t j = 0; j < L; ++j) o[j] = ur[j] * pa[j] + vr[j] * pb[j] + pc[j];
    } else {
      for (int64_t j = 0; j < L; ++j) o[j] = ur[j] * pa[j] + pc[j];
    }
  }
}

// exp(x) to about 1 ulp for x in [-87, 88] (Cephes' expf: 2^n * p(r), r = x - n ln 2), written so
// that the loops below vectorise (libm's expf does not). The caller clamps x to that range.
static inline float exp_unclamped(float x) {
  // round to nearest: add and subtract 1.5 * 2^23 (|x * log2(e)| < 2^22)
  const float n = (x * 1.44269504088896341f + 12582912.0f) - 12582912.0f;
  const float r = x - n * 0.693359375f + n * 2.12194440e-4f;
  float q = 1.9875691500e-4f;
  q = q * r + 1.3981999507e-3f;
  q = q * r + 8.3334519073e-3f;
  q = q * r + 4.1665795894e-2f;
  q = q * r + 1.6666665459e-1f;
  q = q * r + 5.0000001201e-1f;
  const float e = q * r * r + r + 1.0f;
  const int32_t bits = (static_cast<int32_t>(n) + 127) << 23;
  float scale;
  std::memcpy(&scale, &bits, sizeof(scale));
  return e * scale;
}

// z = u * a + c and the clamped exponent argument -z of a row, in two buffers. The SiLU loops read
// them in a second pass: with the clamp in the same loop as the exp, GCC's vectorised code blends
// over the clamp's cases.
static inline void row_z(const float* __restrict__ u, const float* __restrict__ a,
                         const float* __restrict__ c, float* __restrict__ z,
                         float* __restrict__ minus_z, int64_t L) {
  for (int64_t j = 0; j < L; ++j) {
    z[j] = u[j] * a[j] + c[j];
    minus_z[j] = std::min(std::max(-z[j], -87.0f), 88.0f);
  }
}

// out = silu(u * a[k] + c[k]).
static void affine_silu(const float* u, float* out, int64_t HW, int64_t C, const float* a, const float* c) {
  const int64_t L = row_len(HW, C), rows = HW * C / L;
  std::vector<float> at(L), ct(L), zt(L), nt(L);
  for (int64_t j = 0; j < L; ++j) { at[j] = a[j % C]; ct[j] = c[j % C]; }
  for (int64_t r = 0; r < rows; ++r) {
    row_z(u + r * L, at.data(), ct.data(), zt.data(), nt.data(), L);
    const float* __restrict__ z = zt.data();  // read-only from here to the row's end
    const float* __restrict__ minus_z = nt.data();
    float* __restrict__ o = out + r * L;
    for (int64_t j = 0; j < L; ++j) o[j] = z[j] * (1.0f / (1.0f + exp_unclamped(minus_z[j])));
  }
}

// Backward through y = silu(z), z = x * a[k] + c[k]: gz = gy * silu'(z) into gz_out.
static void silu_grad(const float* gy, const float* x, float* gz_out, int64_t HW, int64_t C, const float* a,
                      const float* c) {
  const int64_t L = row_len(HW, C), rows = HW * C / L;
  std::vector<float> at(L), ct(L), zt(L), nt(L);
  for (int64_t j = 0; j < L; ++j) { at[j] = a[j % C]; ct[j] = c[j % C]; }
  for (int64_t r = 0; r < rows; ++r) {
    row_z(x + r * L, at.data(), ct.data(), zt.data(), nt.data(), L);
    const float* __restrict__ z = zt.data();  // read-only from here to the row's end
    const float* __restrict__ minus_z = nt.data();
    const float* __restrict__ gr = gy + r * L;
    float* __restrict__ o = gz_out + r * L;
    for (int64_t j = 0; j < L; ++j) {
      const float sg = 1.0f / (1.0f + exp_unclamped(minus_z[j]));
      o[j] = gr[j] * sg * (1.0f + z[j] * (1.0f - sg));
    }
  }
}

// x: channels-last (B, C, H, W) float32, seen as (B, HW, C). Returns y = GroupNorm(x) (or
// silu(GroupNorm(x)) with `silu`), mean (B, G), rstd (B, G).
std::vector<torch::Tensor> gn_forward(torch::Tensor x, torch::Tensor weight, torch::Tensor bias,
                                      int64_t groups, double eps, bool silu) {
  const int64_t B = x.size(0), C = x.size(1), HW = x.numel() / (B * C), Cg = C / groups;
  auto y = torch::empty_like(x);
  auto mean = torch::empty({B, groups}, x.options());
  auto rstd = torch::empty({B, groups}, x.options());
  const float* xp = x.data_ptr<float>();
  const float* wp = weight.data_ptr<float>();
  const float* bp = bias.data_ptr<float>();
  float* yp = y.data_ptr<float>();
  float* mp = mean.data_ptr<float>();
  float* rp = rstd.data_ptr<float>();
  at::parallel_for(0, B, 1, [&](int64_t b0, int64_t b1) {
    std::vector<double> s1(C), s2(C);
    std::vector<float> a(C), c(C);
    for (int64_t b = b0; b < b1; ++b) {
      const float* xb = xp + b * HW * C;
      float* yb = yp + b * HW * C;
      std::fill(s1.begin(), s1.end(), 0.0);
      std::fill(s2.begin(), s2.end(), 0.0);
      channel_sums(xb, xb, HW, C, s1.data(), s2.data(), /*product=*/false);
      const double n = static_cast<double>(HW * Cg);
      for (int64_t g = 0; g < groups; ++g) {
        double m = 0.0, q = 0.0;
        for (int64_t k = g * Cg; k < (g + 1) * Cg; ++k) { m += s1[k]; q += s2[k]; }
        m /= n;
        const double var = std::max(q / n - m * m, 0.0);
        const double r = 1.0 / std::sqrt(var + eps);
        mp[b * groups + g] = static_cast<float>(m);
        rp[b * groups + g] = static_cast<float>(r);
        for (int64_t k = g * Cg; k < (g + 1) * Cg; ++k) {
          a[k] = static_cast<float>(r * wp[k]);
          c[k] = static_cast<float>(bp[k] - m * r * wp[k]);
        }
      }
      if (silu) {
        affine_silu(xb, yb, HW, C, a.data(), c.data());
      } else {
        affine(xb, nullptr, yb, HW, C, a.data(), nullptr, c.data());
      }
    }
  });
  return {y, mean, rstd};
}

// Returns grad_x (channels-last), grad_weight (C), grad_bias (C). With `silu`, gy is the
// gradient of silu(GroupNorm(x)).
std::vector<torch::Tensor> gn_backward(torch::Tensor gy, torch::Tensor x, torch::Tensor weight,
                                       torch::Tensor bias, torch::Tensor mean, torch::Tensor rstd,
                                       int64_t groups, bool silu) {
  const int64_t B = x.size(0), C = x.size(1), HW = x.numel() / (B * C), Cg = C / groups;
  auto gx = torch::empty_like(x);
  auto gz_all = silu ? torch::empty_like(x) : gy;
  const float* bp = bias.data_ptr<float>();
  float* gzp = gz_all.data_ptr<float>();
  auto ds_all = torch::empty({B, C}, x.options().dtype(torch::kFloat64));
  auto db_all = torch::empty({B, C}, x.options().dtype(torch::kFloat64));
  const float* gp = gy.data_ptr<float>();
  const float* xp = x.data_ptr<float>();
  const float* wp = weight.data_ptr<float>();
  const float* mp = mean.data_ptr<float>();
  const float* rp = rstd.data_ptr<float>();
  float* gxp = gx.data_ptr<float>();
  double* dsp = ds_all.data_ptr<double>();
  double* dbp = db_all.data_ptr<double>();
  at::parallel_for(0, B, 1, [&](int64_t b0, int64_t b1) {
    std::vector<float> a(C), c(C), c2(C), c3(C);
    for (int64_t b = b0; b < b1; ++b) {
      const float* xb = xp + b * HW * C;
      const float* gb = gp + b * HW * C;
      float* gxb = gxp + b * HW * C;
      double* ds = dsp + b * C;
      double* db = dbp + b * C;
      for (int64_t k = 0; k < C; ++k) { ds[k] = 0.0; db[k] = 0.0; }
      if (silu) {
        for (int64_t k = 0; k < C; ++k) {
          const double m = mp[b * groups + k / Cg], r = rp[b * groups + k / Cg];
          a[k] = static_cast<float>(r * wp[k]);
          c[k] = static_cast<float>(bp[k] - m * r * wp[k]);
        }
        float* gzb = gzp + b * HW * C;
        silu_grad(gb, xb, gzb, HW, C, a.data(), c.data());
        gb = gzb;
      }
      channel_sums(gb, xb, HW, C, db, ds, /*product=*/true);
      const double n = static_cast<double>(HW * Cg);
      for (int64_t g = 0; g < groups; ++g) {
        double dsg = 0.0, dbg = 0.0;
        for (int64_t k = g * Cg; k < (g + 1) * Cg; ++k) { dsg += ds[k] * wp[k]; dbg += db[k] * wp[k]; }
        const double m = mp[b * groups + g], r = rp[b * groups + g];
        const double k2 = (dbg * m - dsg) * r * r * r / n;
        const double k3 = -k2 * m - dbg * r / n;
        for (int64_t k = g * Cg; k < (g + 1) * Cg; ++k) {
          a[k] = static_cast<float>(r * wp[k]);
          c2[k] = static_cast<float>(k2);
          c3[k] = static_cast<float>(k3);
        }
      }
      affine(gb, xb, gxb, HW, C, a.data(), c2.data(), c3.data());
    }
  });
  // grad_weight[c] = sum_b (ds - db * mean) * rstd, grad_bias[c] = sum_b db.
  auto m_c = mean.to(torch::kFloat64).repeat_interleave(Cg, 1);
  auto r_c = rstd.to(torch::kFloat64).repeat_interleave(Cg, 1);
  auto gw = ((ds_all - db_all * m_c) * r_c).sum(0).to(torch::kFloat32);
  auto gbias = db_all.sum(0).to(torch::kFloat32);
  return {gx, gw, gbias};
}
