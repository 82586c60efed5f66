//! Small element-wise and vector kernels of the learning hot loops.
//!
//! The crate is built for the baseline x86-64 target (SSE2), which would leave the
//! 512-bit units of the training machine idle. Each kernel here is written once as plain
//! scalar Rust and compiled three times: for AVX-512, for AVX2 and for the baseline; the
//! fastest variant the CPU supports is picked at run time. Rust never contracts `a * b + c`
//! into a fused multiply-add on its own, the one kernel that fuses ([`gemm64`]) asks for
//! it explicitly with `mul_add` (a single rounding on every variant; the baseline one
//! computes it in software, slowly), and every reduction runs in a fixed order, so all
//! three variants return the same bits.

/// Defines `pub(crate) fn $name(args)` that dispatches at run time to a copy of `$body`
/// compiled with AVX-512 or AVX2 enabled, falling back to the baseline build.
macro_rules! multiversion {
    ($(#[$meta:meta])* fn $name:ident($($arg:ident : $ty:ty),* $(,)?) $(-> $ret:ty)? $body:block) => {
        $(#[$meta])*
        pub(crate) fn $name($($arg: $ty),*) $(-> $ret)? {
            #[inline(always)]
            fn generic($($arg: $ty),*) $(-> $ret)? $body

            #[cfg(target_arch = "x86_64")]
            {
                #[target_feature(enable = "avx512f,avx512vl,avx2,fma")]
                unsafe fn avx512($($arg: $ty),*) $(-> $ret)? { generic($($arg),*) }
                #[target_feature(enable = "avx2,fma")]
                unsafe fn avx2($($arg: $ty),*) $(-> $ret)? { generic($($arg),*) }
                if std::arch::is_x86_feature_detected!("avx512f")
                    && std::arch::is_x86_feature_detected!("avx512vl")
                {
                    // SAFETY: the CPU supports every feature the variant was compiled for.
                    return unsafe { avx512($($arg),*) };
                }
                if std::arch::is_x86_feature_detected!("avx2")
                    && std::arch::is_x86_feature_detected!("fma")
                {
                    // SAFETY: as above.
                    return unsafe { avx2($($arg),*) };
                }
            }
            generic($($arg),*)
        }
    };
}

/// Lanes of the partial sums in [`dot`]: the reduction order is fixed by this constant,
/// never by the vector width of the machine.
const LANES: usize = 16;

/// Row count [`matvec_bias`] is specialised for: the hidden width of the networks
/// (`nn::HIDDEN` is this constant, so the kernels do not depend on the networks).
pub(crate) const MATVEC_ROWS: usize = 64;

/// tanh of one value: a [13/6] minimax rational approximation on [-7.9, 7.9] (the one of
/// Eigen's `generic_fast_tanh_float`), within 2e-7 of the exact tanh; exact for tiny inputs
/// and +-1 beyond the clamp. Branch-free, so that loops over it vectorise.
#[inline(always)]
pub(crate) fn tanh1(x_in: f32) -> f32 {
    const CLAMP: f32 = 7.905_311;
    let x = x_in.clamp(-CLAMP, CLAMP);
    let x2 = x * x;
    let mut p = -2.760_768_5e-16_f32;
    p = p * x2 + 2.000_188e-13;
    p = p * x2 + -8.604_672e-11;
    p = p * x2 + 5.122_297e-8;
    p = p * x2 + 1.485_722_4e-5;
    p = p * x2 + 6.372_619_3e-4;
    p = p * x2 + 4.893_524_6e-3;
    p *= x;
    let mut q = 1.198_258_4e-6_f32;
    q = q * x2 + 1.185_347_1e-4;
    q = q * x2 + 2.268_434_6e-3;
    q = q * x2 + 4.893_525e-3;
    let y = p / q;
    if x_in.abs() < 4e-4 {
        x_in
    } else {
        y
    }
}

multiversion! {
    /// For each of the `z.len() / bias.len()` columns of `z` (column-major, `bias.len()`
    /// rows): `z = tanh(z + bias)`.
    fn bias_tanh_inplace(z: &mut [f32], bias: &[f32]) {
        let rows = bias.len();
        if rows == 0 {
            return;
        }
        for col in z.chunks_exact_mut(rows) {
            for (v, b) in col.iter_mut().zip(bias) {
                *v = tanh1(*v + *b);
            }
        }
    }
}

multiversion! {
    /// `d *= 1 - h^2` element-wise: the tanh derivative expressed by its output.
    fn tanh_backward_inplace(d: &mut [f32], h: &[f32]) {
        for (g, y) in d.iter_mut().zip(h) {
            *g *= 1.0 - *y * *y;
        }
    }
}

multiversion! {
    /// `y = bias + W x` for a column-major `W` of `y.len()` rows and `x.len()` columns,
    /// summed over the columns in ascending order.
    fn matvec_bias(w: &[f32], x: &[f32], bias: &[f32], y: &mut [f32]) {
        let rows = y.len();
        if rows == MATVEC_ROWS {
            // The hidden width: the partial sums stay in registers across the columns.
            let mut acc = [0.0f32; MATVEC_ROWS];
            acc.copy_from_slice(&bias[..MATVEC_ROWS]);
            for (col, xk) in w.chunks_exact(MATVEC_ROWS).zip(x) {
                for i in 0..MATVEC_ROWS {
                    acc[i] += col[i] * *xk;
                }
            }
            y.copy_from_slice(&acc);
            return;
        }
        y.copy_from_slice(bias);
        for (col, xk) in w.chunks_exact(rows).zip(x) {
            for (yi, wi) in y.iter_mut().zip(col) {
                *yi += *wi * *xk;
            }
        }
    }
}

multiversion! {
    /// `c = a b` for a column-major `a` of 64 rows and `k` columns, a `k x m` matrix `b`
    /// whose element `(r, j)` is `b[r * rs + j * cs]` (so transposes are free), and a
    /// column-major `c` of 64 rows and `m` columns. Four columns of `c` at a time stay in
    /// registers while `a` streams from L1; no packing, which dominates matrixmultiply's
    /// cost at these small sizes. Every element is a fused multiply-add chain over `r` in
    /// ascending order.
    fn gemm64(a: &[f32], k: usize, b: &[f32], rs: usize, cs: usize, m: usize, c: &mut [f32]) {
        gemm_rows::<MATVEC_ROWS, GEMM_BLOCK>(a, k, b, rs, cs, m, c);
    }
}

multiversion! {
    /// [`gemm64`] for an `a` (and `c`) of 32 rows: the any-size network's layers.
    fn gemm32(a: &[f32], k: usize, b: &[f32], rs: usize, cs: usize, m: usize, c: &mut [f32]) {
        gemm_rows::<32, GEMM_BLOCK>(a, k, b, rs, cs, m, c);
    }
}

multiversion! {
    /// [`gemm64`] for an `a` (and `c`) of 96 rows, three columns of `c` in registers.
    fn gemm96(a: &[f32], k: usize, b: &[f32], rs: usize, cs: usize, m: usize, c: &mut [f32]) {
        gemm_rows::<96, 3>(a, k, b, rs, cs, m, c);
    }
}

multiversion! {
    /// [`gemm64`] for an `a` (and `c`) of 128 rows, two columns of `c` in registers.
    fn gemm128(a: &[f32], k: usize, b: &[f32], rs: usize, cs: usize, m: usize, c: &mut [f32]) {
        gemm_rows::<128, 2>(a, k, b, rs, cs, m, c);
    }
}

/// [`gemm64`] for an `a` (and `c`) of `rows` rows: the kernel built for that row count
/// (32, 64, 96 or 128, the widths an `nn::Mlp` may have), else a plain loop with the
/// same fused multiply-add chains in the same order, so every row count gives the bits
/// of the others' formula.
#[allow(clippy::too_many_arguments)]
pub(crate) fn gemm_rows_of(
    rows: usize,
    a: &[f32],
    k: usize,
    b: &[f32],
    rs: usize,
    cs: usize,
    m: usize,
    c: &mut [f32],
) {
    match rows {
        32 => gemm32(a, k, b, rs, cs, m, c),
        64 => gemm64(a, k, b, rs, cs, m, c),
        96 => gemm96(a, k, b, rs, cs, m, c),
        128 => gemm128(a, k, b, rs, cs, m, c),
        _ => {
            for j in 0..m {
                for i in 0..rows {
                    let mut acc = 0.0f32;
                    for r in 0..k {
                        acc = a[r * rows + i].mul_add(b[r * rs + j * cs], acc);
                    }
                    c[j * rows + i] = acc;
                }
            }
        }
    }
}

/// The product of [`gemm64`] for `a` and `c` of `R` rows, `C` columns of `c` at a time.
#[inline(always)]
fn gemm_rows<const R: usize, const C: usize>(
    a: &[f32],
    k: usize,
    b: &[f32],
    rs: usize,
    cs: usize,
    m: usize,
    c: &mut [f32],
) {
    let a = &a[..R * k];
    let c = &mut c[..R * m];
    let mut j = 0;
    while j + C <= m {
        gemm64_block::<R, C>(a, k, b, rs, cs, j, c);
        j += C;
    }
    while j < m {
        gemm64_block::<R, 1>(a, k, b, rs, cs, j, c);
        j += 1;
    }
}

/// Columns of `c` that [`gemm64`] keeps in registers at once: 6 x 4 zmm accumulators.
const GEMM_BLOCK: usize = 5;

/// Columns `j..j + C` of [`gemm64`]'s product (`R` rows).
#[inline(always)]
fn gemm64_block<const R: usize, const C: usize>(
    a: &[f32],
    k: usize,
    b: &[f32],
    rs: usize,
    cs: usize,
    j: usize,
    c: &mut [f32],
) {
    let mut acc = [[0.0f32; R]; C];
    if rs == 1 {
        // b column-major (forward, input gradient): C contiguous columns.
        let cols: [&[f32]; C] = core::array::from_fn(|q| &b[(j + q) * cs..(j + q) * cs + k]);
        for (r, col) in a.chunks_exact(R).enumerate() {
            let bv: [f32; C] = core::array::from_fn(|q| cols[q][r]);
            for q in 0..C {
                for i in 0..R {
                    acc[q][i] = col[i].mul_add(bv[q], acc[q][i]);
                }
            }
        }
    } else {
        for (r, col) in a.chunks_exact(R).enumerate() {
            let base = r * rs + j * cs;
            let bv: [f32; C] = core::array::from_fn(|q| b[base + q * cs]);
            for q in 0..C {
                for i in 0..R {
                    acc[q][i] = col[i].mul_add(bv[q], acc[q][i]);
                }
            }
        }
    }
    for q in 0..C {
        c[(j + q) * R..(j + q + 1) * R].copy_from_slice(&acc[q]);
    }
}

multiversion! {
    /// Dot product in a fixed order: `LANES` interleaved partial sums, then the tail, then
    /// the partial sums added in ascending order.
    fn dot(a: &[f32], b: &[f32]) -> f32 {
        let n = a.len().min(b.len());
        let (a, b) = (&a[..n], &b[..n]);
        let mut acc = [0.0f32; LANES];
        let mut ca = a.chunks_exact(LANES);
        let mut cb = b.chunks_exact(LANES);
        for (x, y) in (&mut ca).zip(&mut cb) {
            for i in 0..LANES {
                acc[i] += x[i] * y[i];
            }
        }
        let mut tail = 0.0f32;
        for (x, y) in ca.remainder().iter().zip(cb.remainder()) {
            tail += *x * *y;
        }
        let mut s = 0.0f32;
        for v in acc {
            s += v;
        }
        s + tail
    }
}

multiversion! {
    /// `y += alpha * x`.
    fn axpy(alpha: f32, x: &[f32], y: &mut [f32]) {
        for (yi, xi) in y.iter_mut().zip(x) {
            *yi += alpha * *xi;
        }
    }
}

multiversion! {
    /// Adds every column of the column-major `m` (with `out.len()` rows) to `out`, columns
    /// in ascending order: the bias gradient of a batch.
    fn add_column_sums(m: &[f32], out: &mut [f32]) {
        let rows = out.len();
        if rows == 0 {
            return;
        }
        for col in m.chunks_exact(rows) {
            for (o, v) in out.iter_mut().zip(col) {
                *o += *v;
            }
        }
    }
}

multiversion! {
    /// Sum of squares in f64 in a fixed order (for the global gradient norm).
    fn sum_squares(x: &[f32]) -> f64 {
        let mut acc = [0.0f64; 8];
        let mut c = x.chunks_exact(8);
        for v in &mut c {
            for i in 0..8 {
                let f = v[i] as f64;
                acc[i] += f * f;
            }
        }
        let mut s = 0.0f64;
        for v in c.remainder() {
            let f = *v as f64;
            s += f * f;
        }
        for a in acc {
            s += a;
        }
        s
    }
}

multiversion! {
    /// `x *= alpha`.
    fn scale_inplace(alpha: f32, x: &mut [f32]) {
        for v in x.iter_mut() {
            *v *= alpha;
        }
    }
}

multiversion! {
    /// True when every value is finite.
    fn all_finite(x: &[f32]) -> bool {
        let mut bad = 0u32;
        for v in x {
            bad |= (!v.is_finite()) as u32;
        }
        bad == 0
    }
}

multiversion! {
    /// One Adam step as torch's single-tensor implementation: `m += (1-b1) (g - m)`
    /// (torch's `lerp`), `v = b2 v + (1-b2) g^2`,
    /// `p -= step_size * m / (sqrt(v) / bc2_sqrt + eps)`.
    fn adam_update(p: &mut [f32], g: &[f32], m: &mut [f32], v: &mut [f32], c: AdamCoefficients) {
        let AdamCoefficients {
            one_minus_beta1,
            beta2,
            one_minus_beta2,
            step_size,
            bc2_sqrt,
            eps,
        } = c;
        let n = p.len().min(g.len()).min(m.len()).min(v.len());
        let (p, g, m, v) = (&mut p[..n], &g[..n], &mut m[..n], &mut v[..n]);
        for i in 0..n {
            let gi = g[i];
            let mi = m[i] + one_minus_beta1 * (gi - m[i]);
            let vi = beta2 * v[i] + one_minus_beta2 * (gi * gi);
            m[i] = mi;
            v[i] = vi;
            let denom = vi.sqrt() / bc2_sqrt + eps;
            p[i] -= step_size * (mi / denom);
        }
    }
}

/// Independent accumulator chains of [`fma_peak`]: with a 4-cycle FMA latency and two
/// FMA units, at least 8 are needed to keep both busy; 16 leave margin.
const PEAK_CHAINS: usize = 16;

/// Floating-point operations per iteration of [`fma_peak`]: `PEAK_CHAINS` fused
/// multiply-adds (2 operations each) of 16 lanes.
pub(crate) const PEAK_FLOPS_PER_ITERATION: u64 = (PEAK_CHAINS * 16 * 2) as u64;

/// The core's fused multiply-add peak, measured: `iterations` rounds of `PEAK_CHAINS`
/// independent 512-bit FMA chains held in registers (no memory traffic). Returns the
/// operations done (0 when the CPU lacks AVX-512F, which this microbenchmark is for) and
/// a value that depends on every chain so that the work cannot be optimised away.
pub(crate) fn fma_peak(iterations: u64) -> (u64, f32) {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx512f") {
            // SAFETY: the CPU supports AVX-512F, the only feature the function needs.
            let v = unsafe { fma_peak_avx512(iterations) };
            return (iterations * PEAK_FLOPS_PER_ITERATION, v);
        }
    }
    let _ = iterations;
    (0, 0.0)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
fn fma_peak_avx512(iterations: u64) -> f32 {
    use std::arch::x86_64::*;
    // x <- x * a + b with a slightly below 1 stays finite and normal for any count.
    let a = _mm512_set1_ps(0.999_999);
    let b = _mm512_set1_ps(1e-7);
    let mut acc: [__m512; PEAK_CHAINS] =
        core::array::from_fn(|k| _mm512_set1_ps(1.0 + k as f32 * 1e-3));
    for _ in 0..iterations {
        for x in acc.iter_mut() {
            *x = _mm512_fmadd_ps(*x, a, b);
        }
    }
    let mut sum = _mm512_setzero_ps();
    for x in acc {
        sum = _mm512_add_ps(sum, x);
    }
    _mm512_reduce_add_ps(sum)
}

/// The scalars of one Adam step, in f32 as torch applies them to f32 tensors.
#[derive(Clone, Copy, Debug)]
pub(crate) struct AdamCoefficients {
    /// `1 - beta1`.
    pub one_minus_beta1: f32,
    /// `beta2`.
    pub beta2: f32,
    /// `1 - beta2`.
    pub one_minus_beta2: f32,
    /// `lr / (1 - beta1^t)`.
    pub step_size: f32,
    /// `sqrt(1 - beta2^t)`.
    pub bc2_sqrt: f32,
    /// Epsilon.
    pub eps: f32,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tanh_matches_exact_tanh() {
        let mut worst = 0.0f64;
        let mut x = -12.0f32;
        while x < 12.0 {
            let err = (tanh1(x) as f64 - (x as f64).tanh()).abs();
            worst = worst.max(err);
            x += 1e-3;
        }
        assert!(worst < 1e-6, "worst error {worst}");
        assert_eq!(tanh1(0.0), 0.0);
        assert_eq!(tanh1(1e-5), 1e-5);
        assert!(tanh1(f32::INFINITY) <= 1.0 && tanh1(f32::INFINITY) > 0.999_999);
        assert!(tanh1(f32::NAN).is_nan());
    }

    #[test]
    fn matvec_and_dot_match_hand_computation() {
        // W = [[1, 2, 3], [4, 5, 6]] column-major.
        let w = [1.0, 4.0, 2.0, 5.0, 3.0, 6.0];
        let mut y = [0.0; 2];
        matvec_bias(&w, &[1.0, -1.0, 2.0], &[0.5, -0.5], &mut y);
        assert_eq!(y, [0.5 + 1.0 - 2.0 + 6.0, -0.5 + 4.0 - 5.0 + 12.0]);
        let a: Vec<f32> = (0..37).map(|i| i as f32).collect();
        let b: Vec<f32> = (0..37).map(|i| (i % 3) as f32).collect();
        let exact: f32 = (0..37).map(|i| (i * (i % 3)) as f32).sum();
        assert_eq!(dot(&a, &b), exact);
    }

    #[test]
    fn gemm64_matches_naive_product_with_strided_b() {
        let k = 7;
        let m = 6;
        let a: Vec<f32> = (0..64 * k).map(|i| ((i * 37) % 11) as f32 - 5.0).collect();
        // b stored row by row: element (r, j) at r * m + j.
        let bt: Vec<f32> = (0..k * m).map(|i| ((i * 13) % 7) as f32 - 3.0).collect();
        let mut c = vec![0.0; 64 * m];
        gemm64(&a, k, &bt, m, 1, m, &mut c);
        for j in 0..m {
            for i in 0..64 {
                let want: f32 = (0..k).map(|r| a[r * 64 + i] * bt[r * m + j]).sum();
                assert_eq!(c[j * 64 + i], want, "c[{i},{j}]");
            }
        }
        // The same product with b stored column-major (the forward pass's layout).
        let b: Vec<f32> = (0..k * m).map(|i| bt[(i % k) * m + i / k]).collect();
        let mut c2 = vec![0.0; 64 * m];
        gemm64(&a, k, &b, 1, k, m, &mut c2);
        assert_eq!(c, c2);
    }

    /// Every row count's kernel (and the plain loop for others) gives the bits of one
    /// fused multiply-add chain per element in ascending order, with non-integer values
    /// whose sums round, for column counts that leave every block size a remainder.
    #[test]
    fn gemm_of_every_width_is_the_same_fused_chain() {
        let k = 9;
        for rows in [32usize, 64, 96, 128, 40] {
            for m in [1usize, 2, 3, 7, 11] {
                let a: Vec<f32> = (0..rows * k)
                    .map(|i| ((i * 37) % 101) as f32 / 7.0 - 7.0)
                    .collect();
                let b: Vec<f32> = (0..k * m)
                    .map(|i| ((i * 13) % 29) as f32 / 3.0 - 4.5)
                    .collect();
                let mut c = vec![f32::NAN; rows * m];
                gemm_rows_of(rows, &a, k, &b, 1, k, m, &mut c);
                for j in 0..m {
                    for i in 0..rows {
                        let mut want = 0.0f32;
                        for r in 0..k {
                            want = a[r * rows + i].mul_add(b[j * k + r], want);
                        }
                        assert_eq!(
                            c[j * rows + i].to_bits(),
                            want.to_bits(),
                            "rows {rows}, m {m}, c[{i},{j}]"
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn fma_peak_counts_its_operations_and_computes() {
        let (flops, v) = fma_peak(1000);
        if flops > 0 {
            assert_eq!(flops, 1000 * 16 * 32);
            // 16 chains of 16 lanes, x <- a x + b from x0 = 1 + k / 1000, in closed form
            // with the f32 constants: x = p + (x0 - p) a^1000, p = b / (1 - a).
            let (a, b) = (0.999_999f32 as f64, 1e-7f32 as f64);
            let p = b / (1.0 - a);
            let want: f64 = (0..16)
                .map(|k| 16.0 * (p + ((1.0 + k as f32 * 1e-3) as f64 - p) * a.powi(1000)))
                .sum();
            // Each step rounds to the ulp near 1 (1.2e-7): up to 6e-5 per chain over 1000.
            assert!((v as f64 - want).abs() < 256.0 * 6e-5, "{v} vs {want}");
        }
    }

    #[test]
    fn column_sums_and_norm() {
        let m = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0];
        let mut out = [1.0, 1.0];
        add_column_sums(&m, &mut out);
        assert_eq!(out, [1.0 + 1.0 + 3.0 + 5.0, 1.0 + 2.0 + 4.0 + 6.0]);
        assert_eq!(sum_squares(&m), 91.0);
        assert!(all_finite(&m));
        assert!(!all_finite(&[1.0, f32::NAN]));
        assert!(!all_finite(&[f32::NEG_INFINITY]));
    }
}
