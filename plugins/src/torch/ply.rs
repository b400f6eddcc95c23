//! `WriteDebugPly`: one binary PLY showing what each stage found, for CloudCompare / MeshLab.
//!
//! The file is written here byte by byte (a PLY header and fixed 16-byte records), so it
//! does not depend on the I/O module's writer and its options.

use std::collections::HashSet;

use nalgebra::Point3;
use seamflow_core::stage::{Inputs, Outputs, PortSpec, Stage, StageContext, StageError};
use seamflow_core::{PortType, stage_params};

/// Colour and layer of each input, in file order.
pub const LAYERS: [(&str, [u8; 3]); 4] = [
    ("cloud", [160, 160, 160]),
    ("band", [255, 0, 0]),
    ("keypoints", [0, 255, 0]),
    ("curve", [0, 0, 255]),
];

/// Bytes of one vertex record: x, y, z (f32), red, green, blue, layer (u8).
pub const RECORD_BYTES: usize = 16;

/// The PLY header for `n` vertices.
pub fn debug_ply_header(n: usize) -> String {
    format!(
        "ply\nformat binary_little_endian 1.0\n\
         comment seamflow debug: grey = cloud, red = feature band, green = key points, blue = curve\n\
         comment layer: 0 = cloud, 1 = band, 2 = key points, 3 = curve\n\
         element vertex {n}\n\
         property float x\nproperty float y\nproperty float z\n\
         property uchar red\nproperty uchar green\nproperty uchar blue\n\
         property uchar layer\nend_header\n"
    )
}

/// A debug PLY from labelled point layers (`layers[k]` drawn in `LAYERS[k]`'s colour). Returns
/// the bytes and the number of non-finite points skipped.
pub fn debug_ply(layers: &[Vec<Point3<f32>>; 4]) -> (Vec<u8>, usize) {
    let mut skipped = 0;
    let finite = |p: &&Point3<f32>| p.coords.iter().all(|c| c.is_finite());
    let n: usize = layers.iter().map(|l| l.iter().filter(finite).count()).sum();
    let header = debug_ply_header(n);
    let mut out = Vec::with_capacity(header.len() + n * RECORD_BYTES);
    out.extend_from_slice(header.as_bytes());
    for (k, layer) in layers.iter().enumerate() {
        let rgb = LAYERS[k].1;
        for p in layer {
            if !finite(&p) {
                skipped += 1;
                continue;
            }
            for c in p.coords.iter() {
                out.extend_from_slice(&c.to_le_bytes());
            }
            out.extend_from_slice(&rgb);
            out.push(k as u8);
        }
    }
    (out, skipped)
}

stage_params! {
    /// One binary little-endian PLY coloured by what each stage found: the cloud grey, the
    /// feature band red, the key points green, the curve blue (plus a `layer` property 0–3 to
    /// filter on). Cloud points that are also band points are written once, red.
    pub struct WriteDebugPly {
        /// Output file (relative paths go into the run's output folder).
        path: String = "debug.ply", unit "",
    }
}

impl Stage for WriteDebugPly {
    fn inputs(&self) -> Vec<PortSpec> {
        vec![
            PortSpec::cloud("cloud", "the (preprocessed) scan, grey").optional(),
            PortSpec::cloud("band", "the seam feature band (e.g. PW), red").optional(),
            PortSpec::new("keypoints", PortType::Polyline, "key points, green").optional(),
            PortSpec::new("curve", PortType::Polyline, "seam curve points, blue").optional(),
        ]
    }
    fn outputs(&self) -> Vec<PortSpec> {
        vec![]
    }
    fn validate(&self) -> Result<(), String> {
        if self.path.trim().is_empty() {
            Err("path must name a file".into())
        } else {
            Ok(())
        }
    }
    fn run(&self, inputs: &Inputs, ctx: &mut StageContext) -> Result<Outputs, StageError> {
        let cloud = inputs.cloud_opt("cloud")?;
        let band = inputs.cloud_opt("band")?;
        let kp = inputs.polyline_opt("keypoints")?;
        let curve = inputs.polyline_opt("curve")?;
        let key = |p: &Point3<f32>| p.coords.map(f32::to_bits);
        let in_band: HashSet<_> = band
            .map(|b| b.points().iter().map(key).collect())
            .unwrap_or_default();
        let poly =
            |p: Option<&std::sync::Arc<seamflow_core::value::Polyline>>| -> Vec<Point3<f32>> {
                p.map(|p| p.points.iter().map(|q| q.cast::<f32>()).collect())
                    .unwrap_or_default()
            };
        let layers = [
            cloud
                .map(|c| {
                    c.points()
                        .iter()
                        .filter(|p| !in_band.contains(&key(p)))
                        .copied()
                        .collect()
                })
                .unwrap_or_default(),
            band.map(|b| b.points().to_vec()).unwrap_or_default(),
            poly(kp),
            poly(curve),
        ];
        let (bytes, skipped) = debug_ply(&layers);
        let written = layers.iter().map(Vec::len).sum::<usize>() - skipped;
        if written == 0 {
            return Err(StageError::failed(
                "nothing to draw: connect at least one non-empty input (cloud, band, keypoints, \
                 curve)",
            ));
        }
        if skipped > 0 {
            ctx.warn(format!(
                "{skipped} non-finite point(s) left out of {}",
                self.path
            ));
        }
        super::writers::write_output(ctx, &self.path, &bytes)?;
        for (k, l) in layers.iter().enumerate() {
            ctx.count(LAYERS[k].0, l.len() as u64);
        }
        Ok(Outputs::new())
    }
}

#[cfg(test)]
mod tests {
    use std::sync::Arc;

    use seamflow_core::io::{Kind, ReadOptions, read_bytes};
    use seamflow_core::registry::Registry;
    use seamflow_core::value::Polyline;
    use seamflow_core::{PointCloud, Value};

    use super::*;

    #[test]
    fn debug_ply_header_size_colours_and_dedup() {
        let dir = tempfile::tempdir().unwrap();
        let p = |x: f32| Point3::new(x, 2.0 * x, -x);
        let cloud = PointCloud::from_points((0..5).map(|i| p(i as f32)).collect());
        let band = PointCloud::from_points(vec![p(3.0), p(10.0)]);
        let kp = Polyline::new((0..3).map(|i| p(20.0 + i as f32).cast()).collect(), true);
        let mut curve_pts: Vec<Point3<f64>> = (0..4).map(|i| p(30.0 + i as f32).cast()).collect();
        curve_pts[2].x = f64::NAN;
        let curve = Polyline::new(curve_pts, true);
        let reg = Registry::builtin();
        let st = reg
            .instantiate("WriteDebugPly", &Default::default())
            .unwrap();
        let mut ctx = StageContext::new("ply", Some(dir.path().to_path_buf()));
        let inputs = Inputs::new()
            .with("cloud", Value::Cloud(Arc::new(cloud)))
            .with("band", Value::Cloud(Arc::new(band)))
            .with("keypoints", Value::Polyline(Arc::new(kp)))
            .with("curve", Value::Polyline(Arc::new(curve)));
        st.run(&inputs, &mut ctx).unwrap();
        assert_eq!(ctx.log().warnings.len(), 1, "the NaN curve point");
        ctx.commit_files().unwrap();
        let bytes = std::fs::read(dir.path().join("debug.ply")).unwrap();
        // 4 cloud (one is in the band) + 2 band + 3 key points + 3 finite curve points
        let n = 12;
        let header = debug_ply_header(n);
        assert!(bytes.starts_with(header.as_bytes()));
        assert!(header.contains("format binary_little_endian 1.0\n"));
        assert!(header.contains(&format!("element vertex {n}\n")));
        assert!(header.ends_with("end_header\n"));
        assert_eq!(bytes.len(), header.len() + n * RECORD_BYTES);
        // records: layer, colour and position
        let body = &bytes[header.len()..];
        let rec = |i: usize| &body[i * RECORD_BYTES..(i + 1) * RECORD_BYTES];
        let layer_of: Vec<u8> = (0..n).map(|i| rec(i)[15]).collect();
        assert_eq!(layer_of, [0, 0, 0, 0, 1, 1, 2, 2, 2, 3, 3, 3]);
        for i in 0..n {
            let k = rec(i)[15] as usize;
            assert_eq!(&rec(i)[12..15], &LAYERS[k].1);
        }
        let x = |i: usize| f32::from_le_bytes(rec(i)[0..4].try_into().unwrap());
        assert_eq!(
            [x(3), x(4), x(5)],
            [4.0, 3.0, 10.0],
            "the shared point is written once, red"
        );
        // and a real PLY reader agrees
        let read = read_bytes(&bytes, Kind::Ply, &ReadOptions::default())
            .ok()
            .unwrap();
        assert_eq!(read.cloud.len(), n);
        assert_eq!(read.cloud.colors().unwrap()[4], [255, 0, 0]);
        assert_eq!(read.cloud.points()[11], Point3::new(33.0, 66.0, -33.0));
    }

    #[test]
    fn nothing_to_draw_is_an_error_and_writes_nothing() {
        let dir = tempfile::tempdir().unwrap();
        let reg = Registry::builtin();
        let st = reg
            .instantiate("WriteDebugPly", &Default::default())
            .unwrap();
        let mut ctx = StageContext::new("ply", Some(dir.path().to_path_buf()));
        let empty = Inputs::new().with(
            "cloud",
            Value::Cloud(Arc::new(PointCloud::from_points(vec![]))),
        );
        let e = st.run(&empty, &mut ctx).unwrap_err().to_string();
        assert!(e.contains("nothing to draw"), "{e}");
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
        assert!(ctx.log().files.is_empty());
    }
}
