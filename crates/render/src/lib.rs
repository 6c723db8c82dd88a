#![doc = include_str!("../README.md")]
// Index loops mirror the 3 × 3 algebra and the pixel grids.
#![allow(clippy::needless_range_loop)]

pub mod depth;
mod frame;
mod raster;
pub mod thumbnail;
mod view;

pub use depth::{depth_views, DepthViews, MAX_DEPTH_SIDE};
pub use thumbnail::{rasterize, render_thumbnail, ThumbnailOptions, FILL, MAX_SIZE};
