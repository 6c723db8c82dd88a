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

use crate::raster::{draw, resolve, Samples};
use crate::view::View;
pub use crate::view::FILL;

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
    /// `[176, 188, 204]`); shading scales it down to [`crate::raster::AMBIENT`] of itself.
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

/// Largest image side [`ThumbnailOptions::size`] is clamped to.
pub const MAX_SIZE: u32 = 2048;

/// Largest side of the supersampled buffer (`size·supersample`).
pub const MAX_SAMPLES_SIDE: u32 = 4096;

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
    resolve(
        &buffer,
        side as usize,
        ss as usize,
        opts.background,
        opts.color,
    )
}

pub(crate) fn clamped_size(size: u32) -> u32 {
    size.clamp(1, MAX_SIZE)
}

pub(crate) fn clamped_supersample(side: u32, supersample: u32) -> u32 {
    // side ≤ MAX_SIZE ≤ MAX_SAMPLES_SIDE, so 1 always fits.
    supersample
        .clamp(1, 8)
        .min((MAX_SAMPLES_SIDE / side).max(1))
}

/// PNG of `side`² RGBA pixels. Writing into memory cannot fail for these
/// dimensions (1..=MAX_SIZE, a buffer of exactly the right length), so an
/// error here is a bug in this module, not a property of the input.
pub(crate) fn encode_png(pixels: &[u8], side: u32) -> Vec<u8> {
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
