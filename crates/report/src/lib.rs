//! The drawing of lidarcal's report, apart from what it says: a self-contained HTML page
//! (`html`: sections, tables, inline style, a content policy that forbids any request), plots
//! as SVG (`plot`, on plotters' SVG backend, without fonts: the browser draws the text), and
//! pictures of point clouds as PNG (`raster`: points projected onto a plane, coloured by
//! source, shaded by how many fall in a pixel). Plain numbers in, text and bytes out; the
//! pipeline decides the content.

pub mod html;
pub mod plot;
pub mod raster;

/// Why a drawing failed.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    /// The plot could not be drawn.
    #[error("plot '{title}': {message}")]
    Plot {
        /// The plot's title.
        title: String,
        /// What went wrong.
        message: String,
    },
    /// The picture could not be encoded.
    #[error("picture: {0}")]
    Picture(String),
}

/// The colours of the lidars (the reference first), distinct on white, as `map.ply` has them.
pub const COLOURS: [[u8; 3]; 8] = [
    [31, 119, 180],
    [255, 127, 14],
    [44, 160, 44],
    [214, 39, 40],
    [148, 103, 189],
    [23, 190, 207],
    [140, 86, 75],
    [227, 119, 194],
];

/// Colour `i` of [`COLOURS`] (cycled).
pub fn colour(i: usize) -> [u8; 3] {
    COLOURS[i % COLOURS.len()]
}
