//! The readers on files written by Open3D 0.20 and PCL 1.13 (tests/fixtures, made by
//! make_fixtures.py and make_pcl_fixtures.sh), checked against the closed form of the shape
//! those scripts sample: a quarter cylinder of radius 25 mm around z, 20 angles x 15 heights,
//! point k = i * 15 + j at (25 cos t_i, 25 sin t_i, 30 j / 14), t_i = (pi/2) i / 19, normal
//! (cos t_i, sin t_i, 0), colour (round(255 i / 19), round(255 j / 14), 100).

use std::path::PathBuf;

use nalgebra::{Point3, Vector3};
use seamflow_core::io::{NonFinite, ReadOptions, read_cloud};

const R: f64 = 25.0;
const NT: usize = 20;
const NZ: usize = 15;
const H: f64 = 30.0;

fn fixture(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../tests/fixtures")
        .join(name)
}

fn grid(k: usize) -> (usize, usize) {
    (k / NZ, k % NZ)
}

fn expected_point(i: usize, j: usize) -> Point3<f64> {
    let t = std::f64::consts::FRAC_PI_2 * i as f64 / (NT - 1) as f64;
    Point3::new(R * t.cos(), R * t.sin(), H * j as f64 / (NZ - 1) as f64)
}

fn expected_normal(i: usize) -> Vector3<f64> {
    let t = std::f64::consts::FRAC_PI_2 * i as f64 / (NT - 1) as f64;
    Vector3::new(t.cos(), t.sin(), 0.0)
}

fn expected_color(i: usize, j: usize) -> [u8; 3] {
    [
        (255.0 * i as f64 / (NT - 1) as f64).round() as u8,
        (255.0 * j as f64 / (NZ - 1) as f64).round() as u8,
        100,
    ]
}

#[derive(Clone, Copy)]
struct Want {
    normals: bool,
    colors: bool,
    /// Largest allowed coordinate error in mm (ascii writers round).
    tol: f64,
}

fn check(name: &str, opts: &ReadOptions, want: Want) -> seamflow_core::io::ReadReport {
    let r = read_cloud(fixture(name), opts).unwrap_or_else(|e| panic!("{e}"));
    let c = &r.cloud;
    assert_eq!(c.len(), NT * NZ, "{name}: {}", r.format);
    assert_eq!(r.dropped_non_finite, 0, "{name}");
    for (k, p) in c.points().iter().enumerate() {
        let (i, j) = grid(k);
        let e = expected_point(i, j);
        let d = (p.cast::<f64>() - e).norm();
        assert!(
            d <= want.tol,
            "{name}: point {k} is {p}, expected {e} (off by {d})"
        );
    }
    match (c.normals(), want.normals) {
        (Some(n), true) => {
            for (k, v) in n.iter().enumerate() {
                let d = (v.cast::<f64>() - expected_normal(grid(k).0)).norm();
                assert!(d <= 1e-5, "{name}: normal {k} is {v} (off by {d})");
            }
        }
        (None, false) => {}
        (got, _) => panic!("{name}: normals present = {}", got.is_some()),
    }
    match (c.colors(), want.colors) {
        (Some(col), true) => {
            for (k, v) in col.iter().enumerate() {
                let (i, j) = grid(k);
                assert_eq!(*v, expected_color(i, j), "{name}: colour {k}");
            }
        }
        (None, false) => {}
        (got, _) => panic!("{name}: colours present = {}", got.is_some()),
    }
    r
}

const FULL: Want = Want {
    normals: true,
    colors: true,
    tol: 1e-5,
};

/// Open3D's ascii PLY prints 6 significant digits (`%g`).
const ASCII6: Want = Want {
    normals: true,
    colors: true,
    tol: 1.5e-4,
};

#[test]
fn open3d_ply_ascii_and_binary() {
    let o = ReadOptions::default();
    let r = check("o3d_ascii.ply", &o, ASCII6);
    assert!(r.format.contains("PLY ascii"), "{}", r.format);
    let r = check("o3d_binary.ply", &o, FULL);
    assert!(r.format.contains("binary_little_endian"), "{}", r.format);
}

#[test]
fn open3d_meshes_skip_their_faces() {
    let o = ReadOptions::default();
    for (name, want) in [
        ("o3d_mesh_ascii.ply", ASCII6),
        ("o3d_mesh_binary.ply", FULL),
    ] {
        let r = check(name, &o, want);
        assert!(
            r.ignored.iter().any(|s| s == "element face (532)"),
            "{:?}",
            r.ignored
        );
    }
}

#[test]
fn open3d_pcd_all_encodings() {
    let o = ReadOptions::default();
    for (name, enc) in [
        ("o3d_ascii.pcd", "DATA ascii"),
        ("o3d_binary.pcd", "DATA binary,"),
        ("o3d_binary_compressed.pcd", "DATA binary_compressed"),
    ] {
        let r = check(name, &o, FULL);
        assert!(r.format.contains(enc), "{name}: {}", r.format);
    }
}

#[test]
fn open3d_text_formats() {
    let o = ReadOptions::default();
    let plain = Want {
        normals: false,
        colors: false,
        tol: 1e-5,
    };
    check("o3d.xyz", &o, plain);
    check(
        "o3d.xyzn",
        &o,
        Want {
            normals: true,
            colors: false,
            tol: 1e-5,
        },
    );
    check(
        "o3d.xyzrgb",
        &o,
        Want {
            normals: false,
            colors: true,
            tol: 1e-5,
        },
    );
}

#[test]
fn pcl_pcd_all_encodings_with_rgb() {
    let o = ReadOptions::default();
    // PCL's ascii writer prints 7 significant digits by default.
    let ascii = Want {
        normals: true,
        colors: true,
        tol: 2e-5,
    };
    // Open3D's uint32 rgb through PCL's converter.
    check("pcl_ascii.pcd", &o, ascii);
    check("pcl_binary.pcd", &o, FULL);
    check("pcl_binary_compressed.pcd", &o, FULL);
    // PCL's own layout: float rgb with alpha 255 (a NaN bit pattern) and a curvature field.
    for name in [
        "pcl_rgbf_ascii.pcd",
        "pcl_rgbf_binary.pcd",
        "pcl_rgbf_compressed.pcd",
    ] {
        let want = if name.contains("ascii") { ascii } else { FULL };
        let r = check(name, &o, want);
        let curv = r.cloud.scalar("curvature").unwrap();
        for (k, v) in curv.iter().enumerate() {
            assert!(
                (*v as f64 - 0.001 * k as f64).abs() < 1e-6,
                "{name}: curvature {k} = {v}"
            );
        }
    }
    // PCL's PLY reader's output: double x y z and normals, float-typed rgb.
    let r = check("pcl_from_ply.pcd", &o, FULL);
    assert!(r.format.contains("DATA binary"), "{}", r.format);
}

#[test]
fn pcl_written_ply_skips_face_and_camera_elements() {
    let o = ReadOptions::default();
    let ascii = Want {
        normals: true,
        colors: true,
        tol: 2e-5,
    };
    for (name, want) in [("pcl_binary.ply", FULL), ("pcl_ascii.ply", ascii)] {
        let r = check(name, &o, want);
        assert!(
            r.ignored.iter().any(|s| s.starts_with("element camera")),
            "{:?}",
            r.ignored
        );
        assert_eq!(r.cloud.scalar("curvature").unwrap()[299], 0.299, "{name}");
    }
}

/// PCL 1.13's PLYWriter describes uint32 rgb as three uchars (writing 4 bytes, or one integer
/// in ascii) and double normals as floats (writing 8 bytes): headers that lie. The readers
/// must refuse them with a clear message, not decode garbage.
#[test]
fn pcl_ply_writer_bugs_are_refused() {
    let o = ReadOptions::default();
    for (name, want) in [
        ("pcl_bug_uint_rgb.ply", "300 more (1.00 per vertex)"),
        ("pcl_bug_double_normals.ply", "3600 more (12.00 per vertex)"),
        (
            "pcl_bug_uint_rgb_ascii.ply",
            "line 38: expected a value for `green`",
        ),
    ] {
        let e = read_cloud(fixture(name), &o).unwrap_err().to_string();
        assert!(e.contains(name) && e.contains(want), "{e}");
    }
}

/// The organised 15 x 20 cloud in metres with NaN pixels where (i + j) % 7 == 3, extra fields
/// intensity (= z in mm) and label (= i), and a 3-count `hist` field that is skipped.
#[test]
fn pcl_organised_clouds_in_metres_with_nan_pixels() {
    let opts = ReadOptions {
        scale: 1000.0,
        non_finite: NonFinite::Drop,
    };
    let kept: Vec<usize> = (0..NT * NZ)
        .filter(|&k| {
            let (i, j) = grid(k);
            (i + j) % 7 != 3
        })
        .collect();
    for name in [
        "pcl_organised_ascii.pcd",
        "pcl_organised_binary.pcd",
        "pcl_organised_compressed.pcd",
    ] {
        let r = read_cloud(fixture(name), &opts).unwrap_or_else(|e| panic!("{e}"));
        let c = &r.cloud;
        assert_eq!(c.len(), kept.len(), "{name}");
        assert_eq!(r.dropped_non_finite, NT * NZ - kept.len(), "{name}");
        assert!(r.format.contains("organised 15×20"), "{}", r.format);
        assert_eq!(r.ignored, vec!["hist[3]"], "{name}");
        let (intensity, label) = (c.scalar("intensity").unwrap(), c.scalar("label").unwrap());
        for (n, &k) in kept.iter().enumerate() {
            let (i, j) = grid(k);
            let e = expected_point(i, j);
            // Metres with 7-9 significant digits, scaled to mm.
            let d = (c.points()[n].cast::<f64>() - e).norm();
            assert!(d <= 1e-4, "{name}: point {n} off by {d}");
            assert_eq!(
                c.colors().unwrap()[n],
                expected_color(i, j),
                "{name}: colour {n}"
            );
            assert!(
                (intensity[n] as f64 - e.z).abs() < 1e-4,
                "{name}: intensity {n}"
            );
            assert_eq!(label[n], i as f32, "{name}: label {n}");
        }
        let fail = ReadOptions {
            scale: 1000.0,
            non_finite: NonFinite::Fail,
        };
        let e = read_cloud(fixture(name), &fail).unwrap_err().to_string();
        // The first NaN pixel is (i, j) = (0, 3): point 3.
        assert!(e.contains(name) && e.contains("finite"), "{e}");
        assert!(e.contains("point 3") || e.contains("line 15"), "{e}");
    }
}

#[test]
fn every_fixture_is_small_and_covered() {
    let dir = fixture("");
    let mut n = 0;
    for entry in std::fs::read_dir(&dir).unwrap() {
        let p = entry.unwrap().path();
        if p.to_string_lossy().contains("_bug_") {
            continue;
        }
        let ext = p
            .extension()
            .map(|e| e.to_string_lossy().into_owned())
            .unwrap_or_default();
        if ["py", "sh", "md"].contains(&ext.as_str()) {
            continue;
        }
        assert!(
            std::fs::metadata(&p).unwrap().len() < 100_000,
            "{}",
            p.display()
        );
        // Every committed cloud must at least read.
        read_cloud(&p, &ReadOptions::default()).unwrap_or_else(|e| panic!("{e}"));
        n += 1;
    }
    assert!(n >= 20, "only {n} fixtures");
}
