//! Thumbnails of meshes: a small software rasterizer that renders a mesh
//! from a canonical view and encodes the picture as PNG.
//!
//! The view comes from the principal axes of the surface, so that the same
//! model uploaded in another pose, size or position gives (almost) the same
//! thumbnail:
//!
//! 1. the area-weighted covariance of the surface gives three orthogonal
//!    axes; the largest is horizontal on screen, the second vertical, and the
//!    camera looks along the third (smallest), where the model is thinnest,
//!    so the picture shows as much of it as one view can;
//! 2. each axis is only defined up to sign; the sign is fixed by the third
//!    moment (skewness) along the axis, then by which side reaches farther,
//!    then by a fixed rule, and one axis is flipped where needed to keep the
//!    frame right-handed (a mirror image would not be the same model);
//! 3. orthographic projection, the projected bounding box fitted into the
//!    image with a margin ([`FILL`]);
//! 4. z-buffered rasterization of the triangles with integer edge functions
//!    and the top-left rule (watertight: a sample on an edge shared by two
//!    triangles belongs to exactly one of them), `supersample`² samples per
//!    pixel, box-filtered down;
//! 5. flat Lambert shading, one directional light from the camera's upper
//!    left plus ambient, two-sided (`|n·l|`) because uploaded meshes often
//!    have inconsistent orientation.
//!
//! Pure computation: no I/O, no global state; the same input gives the same
//! bytes.

/// Options of a thumbnail.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ThumbnailOptions {
    /// Side of the square image in pixels (default 192). Clamped to
    /// `1..=`[`MAX_SIZE`]: a PNG cannot be empty, and a larger "thumbnail"
    /// is a mistake that should not allocate gigabytes.
    pub size: u32,
    /// Samples per pixel along each side (default 2, i.e. 4 samples per
    /// pixel) for anti-aliasing. Clamped to `1..=8`, and lowered where
    /// `size·supersample` would exceed [`MAX_SAMPLES_SIDE`].
    pub supersample: u32,
    /// RGBA of the pixels the model does not cover. Default fully transparent
    /// (`[0, 0, 0, 0]`): the thumbnail sits on whatever the page shows
    /// around it, and the anti-aliased silhouette blends into it through
    /// alpha.
    pub background: [u8; 4],
    /// RGB of the surface under full light (default a light blue grey,
    /// `[176, 188, 204]`); shading scales it down to [`AMBIENT`] of itself.
    pub color: [u8; 3],
}

impl Default for ThumbnailOptions {
    fn default() -> Self {
        ThumbnailOptions {
            size: 192,
            supersample: 2,
            background: [0, 0, 0, 0],
            color: [176, 188, 204],
        }
    }
}

/// Fraction of the image side that the larger side of the model's projected
/// bounding box takes (the rest is an even margin around it).
pub const FILL: f64 = 0.9;

/// Largest image side [`ThumbnailOptions::size`] is clamped to.
pub const MAX_SIZE: u32 = 2048;

/// Largest side of the supersampled buffer (`size·supersample`).
pub const MAX_SAMPLES_SIDE: u32 = 4096;

/// Intensity of a surface that faces away from the light (ambient term);
/// one facing it gets `AMBIENT + DIFFUSE = 1`.
pub const AMBIENT: f64 = 0.25;

/// Weight of the Lambert term.
pub const DIFFUSE: f64 = 1.0 - AMBIENT;

/// Direction towards the light in camera coordinates (x right, y up, z
/// towards the viewer), before normalization: from the upper left, in front.
const LIGHT: [f64; 3] = [-1.0, 1.0, 1.5];

/// Sub-sample precision of the snapped vertex positions: 8 bits, as GPUs do,
/// so that the edge functions are exact integers.
const SUBPIXEL_BITS: u32 = 8;
const SUBPIXEL: i64 = 1 << SUBPIXEL_BITS;

/// Renders the mesh seen from its canonical view and encodes it as PNG
/// (RGBA, 8 bits per channel).
///
/// - `vertices`  #V by 3 vertex positions
/// - `faces`     #F by 3 indices into `vertices`; faces with an index out of
///   range or a non-finite corner are skipped, zero-area faces draw nothing
///
/// Returns the PNG file, `size` by `size` pixels (after clamping, see
/// [`ThumbnailOptions`]). Never fails: a mesh with nothing to draw gives an
/// image of the background only.
pub fn render_thumbnail(
    vertices: &[[f64; 3]],
    faces: &[[u32; 3]],
    opts: &ThumbnailOptions,
) -> Vec<u8> {
    let side = clamped_size(opts.size);
    let pixels = rasterize(vertices, faces, opts);
    encode_png(&pixels, side)
}

/// The same as [`render_thumbnail`] without the PNG encoding.
///
/// - `vertices`  #V by 3 vertex positions
/// - `faces`     #F by 3 indices into `vertices`
///
/// Returns the pixels, `size·size·4` bytes (`size` clamped as documented in
/// [`ThumbnailOptions`]): rows from the top, pixels from
/// the left, RGBA each, straight (not premultiplied) alpha.
pub fn rasterize(vertices: &[[f64; 3]], faces: &[[u32; 3]], opts: &ThumbnailOptions) -> Vec<u8> {
    let side = clamped_size(opts.size);
    let ss = clamped_supersample(side, opts.supersample);
    let n = (side * ss) as usize;
    let mut buffer = Samples::new(n);
    if let Some(view) = View::new(vertices, faces) {
        draw(&view, &mut buffer);
    }
    resolve(&buffer, side as usize, ss as usize, opts)
}

fn clamped_size(size: u32) -> u32 {
    size.clamp(1, MAX_SIZE)
}

fn clamped_supersample(side: u32, supersample: u32) -> u32 {
    // side ≤ MAX_SIZE ≤ MAX_SAMPLES_SIDE, so 1 always fits.
    supersample
        .clamp(1, 8)
        .min((MAX_SAMPLES_SIDE / side).max(1))
}

/// PNG of `side`² RGBA pixels. Writing into memory cannot fail for these
/// dimensions (1..=MAX_SIZE, a buffer of exactly the right length), so an
/// error here is a bug in this module, not a property of the input.
fn encode_png(pixels: &[u8], side: u32) -> Vec<u8> {
    let mut out = Vec::new();
    let mut encoder = png::Encoder::new(&mut out, side, side);
    encoder.set_color(png::ColorType::Rgba);
    encoder.set_depth(png::BitDepth::Eight);
    // Thumbnails are small and made once per upload; `Fast` (fdeflate) is
    // both quick and close to the default ratio on smooth renderings.
    encoder.set_compression(png::Compression::Fast);
    let mut writer = encoder
        .write_header()
        .expect("in-memory PNG header of valid dimensions");
    writer
        .write_image_data(pixels)
        .expect("in-memory PNG data of the announced length");
    writer.finish().expect("in-memory PNG end");
    out
}

// ---------------------------------------------------------------------------
// The canonical view.

/// The mesh in camera space: what [`draw`] needs.
struct View {
    /// #F' by 3 faces kept (all indices in range, all corners finite).
    faces: Vec<[u32; 3]>,
    /// #V by 3 positions in screen space: x to the right and y downwards as
    /// fractions of the image side (the model fitted into [0, 1]², margin
    /// included), z towards the viewer (normalized model units). Only the
    /// entries of vertices used by `faces` are meaningful.
    screen: Vec<[f64; 3]>,
    /// #V by 3 positions in the camera frame (x right, y up, z towards the
    /// viewer; normalized model units) for the face normals.
    camera: Vec<[f64; 3]>,
    /// Unit direction towards the light, camera frame.
    light: [f64; 3],
}

impl View {
    /// The canonical view, or `None` where nothing can be drawn (no valid
    /// face, zero total area, all vertices at one point).
    fn new(vertices: &[[f64; 3]], faces: &[[u32; 3]]) -> Option<View> {
        let finite = |i: u32| {
            vertices
                .get(i as usize)
                .is_some_and(|p| p.iter().all(|c| c.is_finite()))
        };
        let faces: Vec<[u32; 3]> = faces
            .iter()
            .copied()
            .filter(|f| f.iter().all(|&i| finite(i)))
            .collect();
        if faces.is_empty() {
            return None;
        }
        let mut used = vec![false; vertices.len()];
        for f in &faces {
            for &i in f {
                used[i as usize] = true;
            }
        }

        // Normalize into [-0.5, 0.5]³ before any moment: squares and cubes of
        // raw coordinates (1e200, say) would overflow, and a far-away model
        // would lose its digits to the offset. Halving first keeps
        // `hi - lo` from overflowing as well.
        let mut lo = [f64::INFINITY; 3];
        let mut hi = [f64::NEG_INFINITY; 3];
        for (p, _) in vertices.iter().zip(&used).filter(|(_, &u)| u) {
            for k in 0..3 {
                lo[k] = lo[k].min(p[k]);
                hi[k] = hi[k].max(p[k]);
            }
        }
        let mid: [f64; 3] = std::array::from_fn(|k| lo[k] / 2.0 + hi[k] / 2.0);
        let half = (0..3)
            .map(|k| hi[k] / 2.0 - lo[k] / 2.0)
            .fold(0.0, f64::max);
        if half <= 0.0 || half.is_nan() {
            return None;
        }
        let unit: Vec<[f64; 3]> = vertices
            .iter()
            .zip(&used)
            .map(|(p, &u)| {
                if u {
                    std::array::from_fn(|k| (p[k] / 2.0 - mid[k] / 2.0) / half)
                } else {
                    [0.0; 3]
                }
            })
            .collect();

        let frame = principal_frame(&unit, &faces, &used)?;
        let centre = frame.centre;
        let axes = frame.axes;

        // Camera frame: x = first axis, y = second, z = third (towards the
        // viewer; the frame is right-handed, so this is the usual camera).
        let camera: Vec<[f64; 3]> = unit
            .iter()
            .zip(&used)
            .map(|(p, &u)| {
                if u {
                    let d = sub(*p, centre);
                    [dot(d, axes[0]), dot(d, axes[1]), dot(d, axes[2])]
                } else {
                    [0.0; 3]
                }
            })
            .collect();

        let light = normalize(LIGHT);
        let mut view = View {
            faces,
            screen: Vec::new(),
            camera,
            light,
        };
        view.fit(&used)?;
        Some(view)
    }

    /// Fits the projected bounding box into the unit square: fills `screen`.
    /// `None` where the projection has no extent.
    fn fit(&mut self, used: &[bool]) -> Option<()> {
        let mut lo = [f64::INFINITY; 2];
        let mut hi = [f64::NEG_INFINITY; 2];
        for (p, _) in self.camera.iter().zip(used).filter(|(_, &u)| u) {
            for k in 0..2 {
                lo[k] = lo[k].min(p[k]);
                hi[k] = hi[k].max(p[k]);
            }
        }
        let extent = (hi[0] - lo[0]).max(hi[1] - lo[1]);
        if extent <= 0.0 || !extent.is_finite() {
            return None;
        }
        let scale = FILL / extent;
        let (cx, cy) = ((lo[0] + hi[0]) / 2.0, (lo[1] + hi[1]) / 2.0);
        self.screen = self
            .camera
            .iter()
            .map(|p| {
                [
                    0.5 + (p[0] - cx) * scale,
                    // Image rows grow downwards, the camera's y upwards.
                    0.5 - (p[1] - cy) * scale,
                    p[2],
                ]
            })
            .collect();
        Some(())
    }
}

/// Centroid and principal axes of a surface.
struct Frame {
    centre: [f64; 3],
    /// Unit axes by decreasing variance, signs fixed, right-handed.
    axes: [[f64; 3]; 3],
}

/// The area-weighted principal frame of the triangles `faces` over
/// `points` (#V by 3, only entries flagged in `used` are read); `None` where
/// the total area is zero (nothing would be drawn anyway).
///
/// Moments are exact integrals over each triangle (not vertex sums), so the
/// frame does not depend on how finely or evenly the surface is meshed.
fn principal_frame(points: &[[f64; 3]], faces: &[[u32; 3]], used: &[bool]) -> Option<Frame> {
    let corners = |f: &[u32; 3]| f.map(|i| points[i as usize]);
    let areas: Vec<f64> = faces
        .iter()
        .map(|f| {
            let [a, b, c] = corners(f);
            0.5 * norm(cross(sub(b, a), sub(c, a)))
        })
        .collect();
    let total: f64 = areas.iter().sum();
    if total <= 0.0 || !total.is_finite() {
        return None;
    }

    // Centroid of the surface: each triangle's centroid weighted by its area.
    let mut centre = [0.0; 3];
    for (f, &w) in faces.iter().zip(&areas) {
        let [a, b, c] = corners(f);
        for k in 0..3 {
            centre[k] += w * (a[k] + b[k] + c[k]) / 3.0;
        }
    }
    let centre = centre.map(|c| c / total);

    // Second moment about the centroid. Over one triangle with corners
    // d₀, d₁, d₂ (s their sum), ∫ d dᵀ dA = A/12 · (Σ dᵢ dᵢᵀ + s sᵀ).
    let mut cov = [[0.0; 3]; 3];
    for (f, &w) in faces.iter().zip(&areas) {
        let d = corners(f).map(|p| sub(p, centre));
        let s = [
            d[0][0] + d[1][0] + d[2][0],
            d[0][1] + d[1][1] + d[2][1],
            d[0][2] + d[1][2] + d[2][2],
        ];
        for r in 0..3 {
            for c in r..3 {
                let sum = d[0][r] * d[0][c] + d[1][r] * d[1][c] + d[2][r] * d[2][c] + s[r] * s[c];
                cov[r][c] += w / 12.0 * sum;
            }
        }
    }
    // Only the upper triangle was accumulated; mirror it.
    let cov: [[f64; 3]; 3] =
        std::array::from_fn(|r| std::array::from_fn(|c| cov[r.min(c)][r.max(c)] / total));

    let (values, vectors) = symmetric_eigen(cov);
    // Decreasing variance; the sort is stable, so equal values keep the
    // solver's (deterministic) order.
    let mut order = [0usize, 1, 2];
    order.sort_by(|&i, &j| values[j].total_cmp(&values[i]));
    let mut axes: [[f64; 3]; 3] =
        order.map(|k| normalize([vectors[0][k], vectors[1][k], vectors[2][k]]));
    let variances = order.map(|k| values[k].max(0.0));

    // Third moment along each axis. For u linear over a triangle with corner
    // values u₀, u₁, u₂, ∫ u³ dA = A/10 · h₃(u₀, u₁, u₂), h₃ the sum of all
    // ten monomials of degree 3.
    let mut third = [0.0; 3];
    for (f, &w) in faces.iter().zip(&areas) {
        let d = corners(f).map(|p| sub(p, centre));
        for k in 0..3 {
            let [u0, u1, u2] = d.map(|p| dot(p, axes[k]));
            let h3 = u0 * u0 * u0
                + u1 * u1 * u1
                + u2 * u2 * u2
                + u0 * u0 * (u1 + u2)
                + u1 * u1 * (u0 + u2)
                + u2 * u2 * (u0 + u1)
                + u0 * u1 * u2;
            third[k] += w / 10.0 * h3;
        }
    }
    let third = third.map(|m| m / total);

    // Farthest reach on either side of the centroid along each axis.
    let mut reach_lo = [0.0f64; 3];
    let mut reach_hi = [0.0f64; 3];
    for (p, _) in points.iter().zip(used).filter(|(_, &u)| u) {
        let d = sub(*p, centre);
        for k in 0..3 {
            let u = dot(d, axes[k]);
            reach_lo[k] = reach_lo[k].min(u);
            reach_hi[k] = reach_hi[k].max(u);
        }
    }

    let largest = variances[0];
    let confidence: [Confidence; 3] = std::array::from_fn(|k| {
        sign_evidence(
            third[k],
            variances[k],
            largest,
            reach_lo[k],
            reach_hi[k],
            axes[k],
        )
    });
    for k in 0..3 {
        if confidence[k].flip {
            axes[k] = axes[k].map(|c| -c);
        }
    }

    // The three signs were chosen independently; if they make a mirrored
    // frame, give up the least certain one. Where all signs come from
    // moments this never triggers for a rotated copy of the model (moments
    // rotate with it), so the chosen view is the same.
    if dot(cross(axes[0], axes[1]), axes[2]) < 0.0 {
        let mut weakest = 2;
        for k in (0..2).rev() {
            if confidence[k].rank() < confidence[weakest].rank() {
                weakest = k;
            }
        }
        axes[weakest] = axes[weakest].map(|c| -c);
    }
    Some(Frame { centre, axes })
}

/// How an axis's sign was decided.
#[derive(Debug, Clone, Copy)]
struct Confidence {
    /// Whether the solver's axis is to be negated.
    flip: bool,
    /// 2: by the third moment, 1: by the reach, 0: by the fixed rule.
    level: u8,
    /// Strength of the evidence at that level (dimensionless).
    strength: f64,
}

impl Confidence {
    fn rank(&self) -> (u8, f64) {
        (self.level, self.strength)
    }
}

/// Decides the sign of one principal axis. The positive side is the side of
/// the longer tail: positive third moment (skewness); where the surface is
/// symmetric along the axis (skewness zero up to rounding), the side that
/// reaches farther from the centroid; where that is even too, the fixed rule
/// "the largest component of the axis is positive" (not rotation invariant,
/// but then the model is near-symmetric along that axis and both signs give
/// nearly the same picture).
fn sign_evidence(
    third: f64,
    variance: f64,
    largest: f64,
    reach_lo: f64,
    reach_hi: f64,
    axis: [f64; 3],
) -> Confidence {
    // Rounding leaves relative noise around 1e-14 in a symmetric model's
    // moments; well above that, the evidence is real.
    const THRESHOLD: f64 = 1e-8;
    if variance > 1e-12 * largest {
        let skew = third / variance.powf(1.5);
        if skew.abs() > THRESHOLD {
            return Confidence {
                flip: skew < 0.0,
                level: 2,
                strength: skew.abs(),
            };
        }
    }
    let span = reach_hi - reach_lo;
    if span > 0.0 {
        let lean = (reach_hi + reach_lo) / span;
        if lean.abs() > THRESHOLD {
            return Confidence {
                flip: lean < 0.0,
                level: 1,
                strength: lean.abs(),
            };
        }
    }
    let mut big = 0;
    for k in 1..3 {
        if axis[k].abs() > axis[big].abs() {
            big = k;
        }
    }
    Confidence {
        flip: axis[big] < 0.0,
        level: 0,
        strength: 0.0,
    }
}

/// Eigen-decomposition of a symmetric 3×3 matrix by cyclic Jacobi rotations:
/// robust for repeated and zero eigenvalues, and deterministic.
///
/// Returns the eigenvalues (unsorted) and the eigenvectors as the columns of
/// the second result (`vectors[row][k]` belongs to `values[k]`).
fn symmetric_eigen(mut a: [[f64; 3]; 3]) -> ([f64; 3], [[f64; 3]; 3]) {
    let mut v = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    for _sweep in 0..64 {
        let off = a[0][1] * a[0][1] + a[0][2] * a[0][2] + a[1][2] * a[1][2];
        let diag = a[0][0] * a[0][0] + a[1][1] * a[1][1] + a[2][2] * a[2][2];
        if off <= 1e-32 * diag || off.is_nan() {
            break;
        }
        for (p, q) in [(0, 1), (0, 2), (1, 2)] {
            if a[p][q] == 0.0 {
                continue;
            }
            // Rotation in the (p, q) plane that zeroes a[p][q]; t = tan θ,
            // the smaller root, for stability (Numerical Recipes §11.1).
            let theta = (a[q][q] - a[p][p]) / (2.0 * a[p][q]);
            let t = if theta.abs() > 1e150 {
                0.5 / theta
            } else {
                theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt())
            };
            let c = 1.0 / (t * t + 1.0).sqrt();
            let s = t * c;
            let mut j = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
            j[p][p] = c;
            j[q][q] = c;
            j[p][q] = s;
            j[q][p] = -s;
            a = mul(transpose(j), mul(a, j));
            a[p][q] = 0.0;
            a[q][p] = 0.0;
            v = mul(v, j);
        }
    }
    ([a[0][0], a[1][1], a[2][2]], v)
}

// ---------------------------------------------------------------------------
// Rasterization.

/// The supersampled frame: `side`² samples, row-major from the top.
struct Samples {
    side: usize,
    /// Depth of the nearest surface so far (larger is nearer), −∞ where
    /// nothing was drawn.
    depth: Vec<f32>,
    /// Light intensity of that surface, in [AMBIENT, 1].
    shade: Vec<f32>,
}

impl Samples {
    fn new(side: usize) -> Samples {
        Samples {
            side,
            depth: vec![f32::NEG_INFINITY; side * side],
            shade: vec![0.0; side * side],
        }
    }
}

fn draw(view: &View, buffer: &mut Samples) {
    // Snap to fixed point in sub-samples of this buffer: every triangle
    // sharing a vertex sees the same integer position, and the edge
    // functions below are then exact.
    let n = buffer.side;
    let scale = n as f64;
    let snap = |x: f64| (x * scale * SUBPIXEL as f64).round() as i64;
    let points: Vec<[i64; 2]> = view
        .screen
        .iter()
        .map(|p| [snap(p[0]), snap(p[1])])
        .collect();
    for f in &view.faces {
        let [i0, i1, i2] = f.map(|i| i as usize);
        let (mut p1, mut p2) = (points[i1], points[i2]);
        let p0 = points[i0];
        let (z0, mut z1, mut z2) = (view.screen[i0][2], view.screen[i1][2], view.screen[i2][2]);
        let mut area = cross2(p0, p1, p2);
        if area == 0 {
            // Edge-on or degenerate: covers no sample.
            continue;
        }
        if area < 0 {
            // Either winding: the same (clockwise on screen) orientation for
            // every triangle lets one inside test and one tie rule serve all.
            std::mem::swap(&mut p1, &mut p2);
            std::mem::swap(&mut z1, &mut z2);
            area = -area;
        }
        let intensity = face_intensity(view, f) as f32;
        fill_triangle(buffer, [p0, p1, p2], [z0, z1, z2], area, intensity);
    }
}

/// Flat Lambert shading of one face, two-sided.
fn face_intensity(view: &View, f: &[u32; 3]) -> f64 {
    let [a, b, c] = f.map(|i| view.camera[i as usize]);
    let normal = cross(sub(b, a), sub(c, a));
    let len = norm(normal);
    let cos = if len > 0.0 && len.is_finite() {
        dot(normal, view.light).abs() / len
    } else {
        // A sliver whose 3D normal vanished in rounding but whose snapped
        // projection did not: shade it as if it faced the camera.
        view.light[2].abs()
    };
    AMBIENT + DIFFUSE * cos.min(1.0)
}

/// Fills one triangle, clockwise on screen (`area` = twice its area in
/// squared sub-sample units, > 0), testing the centre of each sample in its
/// bounding box against the three edge functions.
fn fill_triangle(buffer: &mut Samples, p: [[i64; 2]; 3], z: [f64; 3], area: i64, intensity: f32) {
    let n = buffer.side as i64;
    let half = SUBPIXEL / 2;
    // Samples whose centres (i·S + S/2) fall within the bounding box.
    let lo_x = p.iter().map(|q| q[0]).min().unwrap_or(0);
    let hi_x = p.iter().map(|q| q[0]).max().unwrap_or(0);
    let lo_y = p.iter().map(|q| q[1]).min().unwrap_or(0);
    let hi_y = p.iter().map(|q| q[1]).max().unwrap_or(0);
    let first = |lo: i64| (lo - half + SUBPIXEL - 1).div_euclid(SUBPIXEL).max(0);
    let last = |hi: i64| (hi - half).div_euclid(SUBPIXEL).min(n - 1);
    let (x0, x1, y0, y1) = (first(lo_x), last(hi_x), first(lo_y), last(hi_y));
    if x0 > x1 || y0 > y1 {
        return;
    }

    // Edge k runs from p[k+1] to p[k+2] (the edge opposite corner k);
    // w_k(q) = cross(p[k+2] − p[k+1], q − p[k+1]) = a_k·qx + b_k·qy + c_k is
    // positive inside and sums to `area`, so w_k/area are barycentrics.
    let mut ea = [0i64; 3];
    let mut eb = [0i64; 3];
    let mut ec = [0i64; 3];
    let mut bias = [0i64; 3];
    for k in 0..3 {
        let (s, e) = (p[(k + 1) % 3], p[(k + 2) % 3]);
        let (dx, dy) = (e[0] - s[0], e[1] - s[1]);
        ea[k] = -dy;
        eb[k] = dx;
        ec[k] = dy * s[0] - dx * s[1];
        // Top-left rule: a sample exactly on an edge is inside only if the
        // edge is a top edge (horizontal, going right in this winding) or a
        // left edge (going up). Of two triangles sharing an edge, which
        // run it in opposite directions, exactly one takes the sample: no
        // gaps, no double hits.
        let top_left = dy < 0 || (dy == 0 && dx > 0);
        bias[k] = if top_left { 0 } else { -1 };
    }

    // Depth as a plane over the screen: z(q) = Σ w_k(q)·z_k / area.
    let inv = 1.0 / area as f64;
    let za = (ea[0] as f64 * z[0] + ea[1] as f64 * z[1] + ea[2] as f64 * z[2]) * inv;
    let zb = (eb[0] as f64 * z[0] + eb[1] as f64 * z[1] + eb[2] as f64 * z[2]) * inv;
    let zc = (ec[0] as f64 * z[0] + ec[1] as f64 * z[1] + ec[2] as f64 * z[2]) * inv;

    let qx0 = x0 * SUBPIXEL + half;
    for y in y0..=y1 {
        let qy = y * SUBPIXEL + half;
        let mut w: [i64; 3] = std::array::from_fn(|k| ea[k] * qx0 + eb[k] * qy + ec[k] + bias[k]);
        let step: [i64; 3] = std::array::from_fn(|k| ea[k] * SUBPIXEL);
        let row = (y * n) as usize;
        let mut qx = qx0;
        for x in x0..=x1 {
            // Inside iff all three biased edge values are ≥ 0: one sign test.
            if (w[0] | w[1] | w[2]) >= 0 {
                let depth = (za * qx as f64 + zb * qy as f64 + zc) as f32;
                let at = row + x as usize;
                // Strictly nearer wins: ties keep the earlier face, which is
                // deterministic in the face order.
                if depth > buffer.depth[at] {
                    buffer.depth[at] = depth;
                    buffer.shade[at] = intensity;
                }
            }
            for k in 0..3 {
                w[k] += step[k];
            }
            qx += SUBPIXEL;
        }
    }
}

/// Box-filters the samples down to `side`² RGBA pixels: the average of the
/// `ss`² samples of each pixel, in premultiplied alpha (so a half-covered
/// pixel over a transparent background is the surface colour at half
/// alpha, not a darkened one).
fn resolve(buffer: &Samples, side: usize, ss: usize, opts: &ThumbnailOptions) -> Vec<u8> {
    let n = buffer.side;
    let per_pixel = (ss * ss) as f64;
    let bg = opts.background;
    let bg_alpha = bg[3] as f64 / 255.0;
    let color = opts.color.map(|c| c as f64);
    let mut out = vec![0u8; side * side * 4];
    for py in 0..side {
        for px in 0..side {
            let mut covered = 0usize;
            let mut light = 0.0f64;
            for sy in 0..ss {
                let row = (py * ss + sy) * n + px * ss;
                for sx in 0..ss {
                    let at = row + sx;
                    if buffer.depth[at] > f32::NEG_INFINITY {
                        covered += 1;
                        light += buffer.shade[at] as f64;
                    }
                }
            }
            let pixel = &mut out[(py * side + px) * 4..][..4];
            if covered == 0 {
                // Exactly the background, not a rounded recomputation of it.
                pixel.copy_from_slice(&bg);
                continue;
            }
            let empty = per_pixel - covered as f64;
            let alpha = (covered as f64 + empty * bg_alpha) / per_pixel;
            for k in 0..3 {
                let premultiplied =
                    (color[k] * light + empty * bg[k] as f64 * bg_alpha) / per_pixel;
                pixel[k] = (premultiplied / alpha).round().clamp(0.0, 255.0) as u8;
            }
            pixel[3] = (alpha * 255.0).round().clamp(0.0, 255.0) as u8;
        }
    }
    out
}

// ---------------------------------------------------------------------------
// Small vector helpers.

fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

fn norm(a: [f64; 3]) -> f64 {
    dot(a, a).sqrt()
}

fn normalize(a: [f64; 3]) -> [f64; 3] {
    let n = norm(a);
    if n > 0.0 {
        a.map(|c| c / n)
    } else {
        a
    }
}

/// Twice the signed area of the screen triangle (positive: clockwise on
/// screen, since y points down).
fn cross2(a: [i64; 2], b: [i64; 2], c: [i64; 2]) -> i64 {
    (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])
}

fn mul(a: [[f64; 3]; 3], b: [[f64; 3]; 3]) -> [[f64; 3]; 3] {
    std::array::from_fn(|r| std::array::from_fn(|c| (0..3).map(|k| a[r][k] * b[k][c]).sum()))
}

fn transpose(a: [[f64; 3]; 3]) -> [[f64; 3]; 3] {
    std::array::from_fn(|r| std::array::from_fn(|c| a[c][r]))
}
