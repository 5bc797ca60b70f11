//! PLY (ascii and binary) through `ply-rs-bw`: the `vertex` element's x y z, and an intensity
//! property when present (`intensity`, `scalar_intensity`, `reflectance`).

use crate::lines::invalid;
use crate::IoError;
use lidarcal_core::{PointCloud, Vec3};
use ply_rs_bw::parser::Parser;
use ply_rs_bw::ply::{DefaultElement, Property};
use std::path::Path;

fn scalar(p: &Property) -> Option<f64> {
    Some(match p {
        Property::Char(v) => *v as f64,
        Property::UChar(v) => *v as f64,
        Property::Short(v) => *v as f64,
        Property::UShort(v) => *v as f64,
        Property::Int(v) => *v as f64,
        Property::UInt(v) => *v as f64,
        Property::Float(v) => *v as f64,
        Property::Double(v) => *v,
        _ => return None,
    })
}

/// Parse a PLY file's bytes; `path` names it in messages.
pub fn parse_ply(path: &Path, bytes: &[u8]) -> Result<PointCloud, IoError> {
    let parser = Parser::<DefaultElement>::new();
    let mut reader = bytes;
    let ply = parser.read_ply(&mut reader).map_err(|e| {
        // The PLY parser's message spans lines (its error, then the I/O error under it):
        // one line here, as every other message.
        let e = e
            .to_string()
            .split_whitespace()
            .collect::<Vec<_>>()
            .join(" ");
        invalid(path, format!("not a readable PLY file: {e}"))
    })?;
    let vertices = ply
        .payload
        .get("vertex")
        .ok_or_else(|| invalid(path, "PLY file has no 'vertex' element"))?;
    let intensity_key = ["intensity", "scalar_intensity", "reflectance"]
        .into_iter()
        .find(|k| vertices.first().is_some_and(|v| v.contains_key(*k)));
    let mut points = Vec::with_capacity(vertices.len());
    let mut intensity = intensity_key.map(|_| Vec::with_capacity(vertices.len()));
    for (k, v) in vertices.iter().enumerate() {
        let get = |name: &str| v.get(name).and_then(scalar);
        let (Some(x), Some(y), Some(z)) = (get("x"), get("y"), get("z")) else {
            return Err(invalid(
                path,
                format!("vertex {k} has no scalar x, y, z properties"),
            ));
        };
        points.push(Vec3::new(x, y, z));
        if let (Some(out), Some(key)) = (&mut intensity, intensity_key) {
            out.push(get(key).unwrap_or(f64::NAN) as f32);
        }
    }
    Ok(PointCloud {
        points,
        intensity,
        time_s: None,
        ring: None,
    })
}
