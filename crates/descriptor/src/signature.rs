//! Point signatures: a descriptor p(x) per vertex, built from the eigenbasis.
//!
//! All three are sums Σ_j φ_j(x)² g_j over eigenpairs with a per-signature
//! weight table g (k by D), so each is one matrix product (Φ∘Φ)·G, O(n·k·D),
//! followed by the per-vertex normalization of eq. 4.

use faer::{Accum, Mat, Par};
use heatseek_spectral::simd::matmul;

use crate::{PointSet, Spectrum};

/// Which signature, with its parameters.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
// Externally tagged (`{"hks": {…}}`): the store's binary encoding (postcard)
// cannot decode internally tagged enums, which need a self-describing format.
#[serde(rename_all = "snake_case")]
pub enum SignatureParams {
    /// Heat kernel signature (eq. 3–4), the paper's.
    Hks(HksParams),
    /// Scale-invariant HKS (Bronstein and Kokkinos, CVPR 2010).
    SiHks(SiHksParams),
    /// Wave kernel signature (Aubry, Schlickewei, Cremers 2011).
    Wks(WksParams),
    /// log K_t(x, x) at the HKS time scales, without eq. 4's normalization
    /// (heatseek's default; see [`log_heat_kernel_signature`]). Last, so
    /// that stored values of the other variants keep their tag. Its time
    /// scales default to [`HksParams::log_default`] where a configuration
    /// leaves them out.
    #[serde(deserialize_with = "log_hks_params")]
    LogHks(HksParams),
}

impl Default for SignatureParams {
    fn default() -> Self {
        SignatureParams::LogHks(HksParams::log_default())
    }
}

/// Reads the parameters of [`SignatureParams::LogHks`] with the log
/// signature's own defaults for missing fields. The same three fields in
/// the same order as [`HksParams`], so a stored value (postcard, which
/// reads fields by position) decodes as before.
fn log_hks_params<'de, D: serde::Deserializer<'de>>(d: D) -> Result<HksParams, D::Error> {
    fn t0() -> f64 {
        HksParams::log_default().t0
    }
    fn alpha() -> f64 {
        HksParams::log_default().alpha
    }
    fn scales() -> usize {
        HksParams::log_default().scales
    }
    #[derive(serde::Deserialize)]
    #[serde(deny_unknown_fields)]
    struct Fields {
        #[serde(default = "t0")]
        t0: f64,
        #[serde(default = "alpha")]
        alpha: f64,
        #[serde(default = "scales")]
        scales: usize,
    }
    let f = <Fields as serde::Deserialize>::deserialize(d)?;
    Ok(HksParams {
        t0: f.t0,
        alpha: f.alpha,
        scales: f.scales,
    })
}

impl SignatureParams {
    /// The dimension D of p(x).
    pub fn dim(&self) -> usize {
        match self {
            SignatureParams::Hks(p) | SignatureParams::LogHks(p) => p.scales,
            SignatureParams::SiHks(p) => p.frequencies,
            SignatureParams::Wks(p) => p.energies,
        }
    }
}

/// HKS time scales t_i = t0·α^(i−1), i = 1..scales (the paper: t0 = 1024,
/// α = 1.32, 6 scales, so t = 1024 … ≈ 4100, on shapes of area A0).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct HksParams {
    pub t0: f64,
    pub alpha: f64,
    pub scales: usize,
}

impl Default for HksParams {
    fn default() -> Self {
        HksParams {
            t0: 1024.0,
            alpha: 1.32,
            scales: 6,
        }
    }
}

impl HksParams {
    /// The time scales of heatseek's default signature (the log HKS): the
    /// paper's α and number of scales from t0 = 512 instead of 1024. Half
    /// the paper's first time is more local (heat spreads over about
    /// √(4t) ≈ 45 instead of 64 on a shape of area A0 = 2e4, whose side is
    /// about 141), which on the benchmark it was chosen on lowered FPR at
    /// FNR = 1% from 6.4% to 4.1% and FPR at 0.1% from 13.7% to 7.2%, EER
    /// within the vocabulary seeds' spread (docs/studies/2026-12-17-retrieval-round2.md,
    /// third pass). Shapes with a fifth cut off are matched a little worse
    /// than at 1024, on all three benchmarks of that study.
    pub fn log_default() -> Self {
        HksParams {
            t0: 512.0,
            ..HksParams::default()
        }
    }

    pub fn times(&self) -> Vec<f64> {
        (0..self.scales)
            .map(|i| self.t0 * self.alpha.powi(i as i32))
            .collect()
    }
}

/// SI-HKS: h(τ) = K_{α^τ}(x, x) sampled at τ = τ_min, τ_min + step, … τ_max;
/// a scaling of the shape shifts and multiplies h; log removes the factor,
/// the derivative in τ removes the constant, and the magnitude of the
/// Fourier transform removes the shift. The first `frequencies` magnitudes
/// are kept.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SiHksParams {
    pub alpha: f64,
    pub tau_min: f64,
    pub tau_max: f64,
    pub tau_step: f64,
    pub frequencies: usize,
}

impl Default for SiHksParams {
    fn default() -> Self {
        SiHksParams {
            alpha: 2.0,
            tau_min: 1.0,
            tau_max: 25.0,
            tau_step: 1.0 / 16.0,
            frequencies: 6,
        }
    }
}

/// WKS: `energies` log-energies spread evenly over [log λ_1, log λ_k], each a
/// Gaussian band of width `variance_factor` × the spacing.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct WksParams {
    pub energies: usize,
    pub variance_factor: f64,
}

impl Default for WksParams {
    fn default() -> Self {
        WksParams {
            energies: 6,
            variance_factor: 7.0,
        }
    }
}

/// The signature `params` names, one row per vertex (#V by D).
pub fn signature(spectrum: &Spectrum, params: &SignatureParams) -> PointSet {
    match params {
        SignatureParams::Hks(p) => heat_kernel_signature(spectrum, p),
        SignatureParams::SiHks(p) => scale_invariant_hks(spectrum, p),
        SignatureParams::Wks(p) => wave_kernel_signature(spectrum, p),
        SignatureParams::LogHks(p) => log_heat_kernel_signature(spectrum, p),
    }
}

/// Heat kernel signature (eq. 3–4): p_i(x) = c(x) K_{t_i}(x, x) with
/// K_t(x, x) = Σ_j e^(−λ_j t) φ_j(x)² and c(x) making ‖p(x)‖₂ = 1.
/// Output: #V by `scales`; rows of invalid (Dirichlet) vertices are 0.
pub fn heat_kernel_signature(spectrum: &Spectrum, params: &HksParams) -> PointSet {
    let times = params.times();
    let g = Mat::from_fn(spectrum.eigenvalues.len(), times.len(), |j, i| {
        (-spectrum.eigenvalues[j] * times[i]).exp()
    });
    let mut h = diagonal_sums(spectrum, &g);
    normalize_rows(&mut h);
    h
}

/// Log heat kernel signature: p_i(x) = log K_{t_i}(x, x), the same sums as
/// [`heat_kernel_signature`] without eq. 4's c(x).
///
/// Why: on the paper's time scales K_t(x, x) decays at nearly the same rate
/// everywhere, so after eq. 4 every p(x) is almost the same unit vector and
/// the information left is a small angle; the magnitude (how much heat stays
/// at x: high at extremities, low on the trunk) is what it threw away. The
/// log keeps it, and makes the k-means distances relative (a factor on
/// K_t is a shift), which suits values that span decades. On the study's
/// first half this alone took the SS-BoF "All" EER from 15% to 13% with
/// hard quantization (docs/studies/2026-12-13-retrieval-study.md).
///
/// Output: #V by `scales`; rows of invalid (Dirichlet) vertices are 0.
pub fn log_heat_kernel_signature(spectrum: &Spectrum, params: &HksParams) -> PointSet {
    let times = params.times();
    let g = Mat::from_fn(spectrum.eigenvalues.len(), times.len(), |j, i| {
        (-spectrum.eigenvalues[j] * times[i]).exp()
    });
    let mut h = diagonal_sums(spectrum, &g);
    for x in 0..spectrum.len() {
        let row = &mut h.data[x * h.dim..(x + 1) * h.dim];
        if spectrum.valid[x] {
            // K_t(x, x) > 0 in exact arithmetic; the floor only guards
            // round-off on a vertex the truncated sum nearly misses.
            row.iter_mut()
                .for_each(|v| *v = v.max(f64::MIN_POSITIVE).ln());
        } else {
            row.iter_mut().for_each(|v| *v = 0.0);
        }
    }
    h
}

/// Scale-invariant HKS (Bronstein and Kokkinos 2010). Output #V by
/// `frequencies`, L2-normalized per vertex.
pub fn scale_invariant_hks(spectrum: &Spectrum, params: &SiHksParams) -> PointSet {
    let steps = ((params.tau_max - params.tau_min) / params.tau_step).floor() as usize + 1;
    let times: Vec<f64> = (0..steps)
        .map(|s| {
            params
                .alpha
                .powf(params.tau_min + s as f64 * params.tau_step)
        })
        .collect();
    let g = Mat::from_fn(spectrum.eigenvalues.len(), times.len(), |j, i| {
        (-spectrum.eigenvalues[j] * times[i]).exp()
    });
    let h = diagonal_sums(spectrum, &g);
    let mut out = PointSet::zeros(h.len(), params.frequencies);
    let mut d = vec![0.0; steps.saturating_sub(1)];
    // The DFT's twiddle factors, once for all vertices.
    let m = d.len() as f64;
    let twiddle: Vec<(f64, f64)> = (0..params.frequencies)
        .flat_map(|w| {
            (0..d.len()).map(move |s| {
                let a = -2.0 * std::f64::consts::PI * w as f64 * s as f64 / m;
                (a.cos(), a.sin())
            })
        })
        .collect();
    for x in 0..h.len() {
        if !spectrum.valid[x] {
            continue;
        }
        let row = h.row(x);
        // Derivative of log h in τ (forward differences).
        for s in 0..d.len() {
            d[s] = (row[s + 1].max(f64::MIN_POSITIVE)).ln() - (row[s].max(f64::MIN_POSITIVE)).ln();
        }
        for (w, o) in out.row_mut(x).iter_mut().enumerate() {
            let (mut re, mut im) = (0.0, 0.0);
            for (v, (c, sn)) in d.iter().zip(&twiddle[w * d.len()..(w + 1) * d.len()]) {
                re += v * c;
                im += v * sn;
            }
            *o = (re * re + im * im).sqrt();
        }
    }
    normalize_rows(&mut out);
    out
}

/// Wave kernel signature (Aubry et al. 2011). Output #V by `energies`,
/// L2-normalized per vertex. Zero eigenvalues (constant modes) are left out.
pub fn wave_kernel_signature(spectrum: &Spectrum, params: &WksParams) -> PointSet {
    let lam = &spectrum.eigenvalues;
    let first = spectrum.zero_eigenvalues().min(lam.len().saturating_sub(1));
    let log_l: Vec<f64> = lam.iter().map(|l| l.max(f64::MIN_POSITIVE).ln()).collect();
    let (e_min, e_max) = (log_l[first], log_l[lam.len() - 1]);
    let n_e = params.energies.max(1);
    let delta = (e_max - e_min) / n_e as f64;
    let sigma = (params.variance_factor * delta).max(1e-12);
    let energies: Vec<f64> = (0..n_e)
        .map(|i| e_min + (i as f64 + 0.5) * (e_max - e_min) / n_e as f64)
        .collect();
    let mut g = Mat::from_fn(lam.len(), n_e, |j, i| {
        if j < first {
            0.0
        } else {
            (-(energies[i] - log_l[j]).powi(2) / (2.0 * sigma * sigma)).exp()
        }
    });
    // Each energy band normalized so that Σ_j g_j = 1.
    for i in 0..n_e {
        let s: f64 = (0..lam.len()).map(|j| g[(j, i)]).sum();
        if s > 0.0 {
            for j in 0..lam.len() {
                g[(j, i)] /= s;
            }
        }
    }
    let mut w = diagonal_sums(spectrum, &g);
    normalize_rows(&mut w);
    w
}

/// (Φ∘Φ)·G: Σ_j φ_j(x)² g_{j,i} for every vertex x and column i of `g`
/// (k by D). Eigenpairs whose column of weights is negligible are skipped.
fn diagonal_sums(spectrum: &Spectrum, g: &Mat<f64>) -> PointSet {
    let n = spectrum.len();
    let k_all = spectrum.eigenvalues.len();
    let d = g.ncols();
    // The weights decay with j (e^(−λt) for HKS): stop where every column
    // has fallen below 1e-16 of its largest weight.
    let col_max: Vec<f64> = (0..d)
        .map(|i| (0..k_all).map(|j| g[(j, i)].abs()).fold(0.0, f64::max))
        .collect();
    let k = (0..k_all)
        .rposition(|j| (0..d).any(|i| g[(j, i)].abs() > 1e-16 * col_max[i]))
        .map_or(0, |j| j + 1);
    let phi2 = Mat::from_fn(n, k, |x, j| {
        let v = spectrum.eigenvectors[(x, j)];
        v * v
    });
    let mut h = Mat::<f64>::zeros(n, d);
    matmul(
        h.as_mut(),
        Accum::Replace,
        phi2.as_ref(),
        g.as_ref().subrows(0, k),
        1.0,
        Par::Seq,
    );
    let mut out = PointSet::zeros(n, d);
    for x in 0..n {
        for i in 0..d {
            out.data[x * d + i] = h[(x, i)];
        }
    }
    out
}

/// Eq. 4: c(x) = 1/‖p(x)‖₂; rows that are exactly zero stay zero.
fn normalize_rows(p: &mut PointSet) {
    let d = p.dim;
    for row in p.data.chunks_exact_mut(d.max(1)) {
        let norm = row.iter().map(|v| v * v).sum::<f64>().sqrt();
        if norm > 0.0 {
            row.iter_mut().for_each(|v| *v /= norm);
        }
    }
}
