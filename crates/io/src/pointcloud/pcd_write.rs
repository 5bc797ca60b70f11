//! Writing PCD: binary, fields x y z (f32) and, when present, intensity, t (f32 seconds) and
//! ring (u16), the layout `lidarcal simulate` writes and [`super::pcd::parse_pcd`] reads.

use lidarcal_core::PointCloud;

/// Write a cloud as binary PCD with fields x y z (f32), and intensity, t (f32 seconds) and
/// ring (u16) when present.
pub fn write_pcd(cloud: &PointCloud) -> Vec<u8> {
    let mut fields = vec!["x", "y", "z"];
    let (mut sizes, mut types) = (vec!["4"; 3], vec!["F"; 3]);
    if cloud.intensity.is_some() {
        fields.push("intensity");
        sizes.push("4");
        types.push("F");
    }
    if cloud.time_s.is_some() {
        fields.push("t");
        sizes.push("4");
        types.push("F");
    }
    if cloud.ring.is_some() {
        fields.push("ring");
        sizes.push("2");
        types.push("U");
    }
    let n = cloud.len();
    let mut out = format!(
        "# .PCD v0.7 - written by lidarcal\nVERSION 0.7\nFIELDS {}\nSIZE {}\nTYPE {}\nCOUNT {}\nWIDTH {n}\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {n}\nDATA binary\n",
        fields.join(" "),
        sizes.join(" "),
        types.join(" "),
        vec!["1"; fields.len()].join(" ")
    )
    .into_bytes();
    for i in 0..n {
        let p = cloud.points[i];
        for v in [p.x, p.y, p.z] {
            out.extend_from_slice(&(v as f32).to_le_bytes());
        }
        if let Some(v) = &cloud.intensity {
            out.extend_from_slice(&v[i].to_le_bytes());
        }
        if let Some(v) = &cloud.time_s {
            out.extend_from_slice(&(v[i] as f32).to_le_bytes());
        }
        if let Some(v) = &cloud.ring {
            out.extend_from_slice(&v[i].to_le_bytes());
        }
    }
    out
}
