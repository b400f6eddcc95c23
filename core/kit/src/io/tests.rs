//! Readers and writers on hand-made files: every encoding, every numeric type, and broken
//! input of every kind (each must give an error naming the place, never a panic).

use std::path::{Path, PathBuf};

use nalgebra::{Point3, Vector3};

use super::*;
use crate::rng::Random;

fn dir() -> tempfile::TempDir {
    tempfile::tempdir().unwrap()
}

fn put(dir: &Path, name: &str, bytes: &[u8]) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, bytes).unwrap();
    p
}

fn read(path: &Path) -> Result<ReadReport, IoError> {
    read_cloud(path, &ReadOptions::default())
}

/// The error message for reading `bytes` as file `name`.
fn err(name: &str, bytes: &[u8]) -> String {
    let d = dir();
    let p = put(d.path(), name, bytes);
    match read(&p) {
        Ok(r) => panic!("{name} read without error: {} points", r.cloud.len()),
        Err(e) => {
            let msg = e.to_string();
            assert!(msg.contains(name), "message does not name the file: {msg}");
            msg
        }
    }
}

fn sample_cloud() -> PointCloud {
    let pts: Vec<Point3<f32>> = (0..50)
        .map(|i| Point3::new(i as f32 * 0.5, -(i as f32) / 3.0, 1e-3 * i as f32))
        .collect();
    let normals: Vec<Vector3<f32>> = (0..50)
        .map(|i| Vector3::new((i as f32).cos(), (i as f32).sin(), 0.0))
        .collect();
    let colors: Vec<[u8; 3]> = (0..50u8).map(|i| [i, 255 - i, i * 5]).collect();
    PointCloud::from_points(pts)
        .with_normals(normals)
        .unwrap()
        .with_colors(colors)
        .unwrap()
        .with_scalar("beta", (0..50).map(|i| i as f32 * 0.25).collect())
        .unwrap()
        .with_scalar("label", (0..50).map(|i| (i % 3) as f32).collect())
        .unwrap()
}

fn assert_same(a: &PointCloud, b: &PointCloud, tol: f32) {
    assert_eq!(a.len(), b.len());
    for (p, q) in a.points().iter().zip(b.points()) {
        assert!((p - q).norm() <= tol, "{p} vs {q}");
    }
    match (a.normals(), b.normals()) {
        (Some(x), Some(y)) => x
            .iter()
            .zip(y)
            .for_each(|(m, n)| assert!((m - n).norm() <= tol)),
        (None, None) => {}
        _ => panic!("normals differ in presence"),
    }
    assert_eq!(a.colors(), b.colors());
    let names_a: Vec<&str> = a.scalar_names().collect();
    let names_b: Vec<&str> = b.scalar_names().collect();
    assert_eq!(names_a, names_b);
    for n in names_a {
        assert_eq!(a.scalar(n), b.scalar(n));
    }
}

// ---------------------------------------------------------------- writers and round trips

#[test]
fn every_writer_round_trips_every_attribute() {
    let d = dir();
    let c = sample_cloud();
    for (name, fmt) in [
        ("a.ply", WriteFormat::Ply),
        ("b.ply", WriteFormat::PlyAscii),
        ("c.pcd", WriteFormat::Pcd),
        ("d.pcd", WriteFormat::PcdCompressed),
        ("e.pcd", WriteFormat::PcdAscii),
        ("f.xyz", WriteFormat::Xyz),
        ("g.csv", WriteFormat::Csv),
    ] {
        let p = d.path().join(name);
        write_cloud(&p, &c, fmt).unwrap();
        let r = read(&p).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert_eq!(r.dropped_non_finite, 0);
        // Shortest round-trip float text and binary floats are both exact.
        assert_same(&c, &r.cloud, 0.0);
    }
    // Nothing but the seven files: no temporaries left behind.
    assert_eq!(std::fs::read_dir(d.path()).unwrap().count(), 7);
}

#[test]
fn write_format_follows_the_extension() {
    assert_eq!(
        WriteFormat::for_path(Path::new("a/b.PLY")).unwrap(),
        WriteFormat::Ply
    );
    assert_eq!(
        WriteFormat::for_path(Path::new("x.pcd")).unwrap(),
        WriteFormat::Pcd
    );
    assert_eq!(
        WriteFormat::for_path(Path::new("x.csv")).unwrap(),
        WriteFormat::Csv
    );
    assert_eq!(
        WriteFormat::for_path(Path::new("x.txt")).unwrap(),
        WriteFormat::Xyz
    );
    assert!(WriteFormat::for_path(Path::new("x.las")).is_err());
    assert_eq!(
        WriteFormat::parse("pcd_compressed").unwrap(),
        WriteFormat::PcdCompressed
    );
    assert!(WriteFormat::parse("vtk").unwrap_err().contains("ply_ascii"));
}

#[test]
fn writing_replaces_atomically_and_failures_name_the_file() {
    let d = dir();
    let p = d.path().join("out.ply");
    std::fs::write(&p, b"old").unwrap();
    write_cloud(&p, &sample_cloud(), WriteFormat::Ply).unwrap();
    assert_eq!(read(&p).unwrap().cloud.len(), 50);
    let missing = d.path().join("no/such/dir/out.ply");
    let e = write_cloud(&missing, &sample_cloud(), WriteFormat::Ply).unwrap_err();
    assert!(e.to_string().contains("no/such/dir/out.ply"), "{e}");
}

#[test]
fn pcd_packed_colour_type_follows_pcl() {
    let head = |f| {
        let b = encode(&sample_cloud(), f);
        let t = String::from_utf8_lossy(&b[..400]).into_owned();
        t.lines()
            .find(|l| l.starts_with("TYPE"))
            .unwrap()
            .to_string()
    };
    assert_eq!(head(WriteFormat::PcdAscii), "TYPE F F F F F F U F F");
    assert_eq!(head(WriteFormat::Pcd), "TYPE F F F F F F F F F");
}

#[test]
fn lzf_compressed_pcd_is_smaller_for_smooth_data() {
    let pts: Vec<Point3<f32>> = (0..10_000)
        .map(|i| Point3::new((i % 100) as f32, (i / 100) as f32, 0.0))
        .collect();
    let c = PointCloud::from_points(pts);
    let plain = encode(&c, WriteFormat::Pcd);
    let packed = encode(&c, WriteFormat::PcdCompressed);
    assert!(
        packed.len() * 2 < plain.len(),
        "{} vs {}",
        packed.len(),
        plain.len()
    );
}

// ---------------------------------------------------------------- options and helpers

#[test]
fn units_scale_positions_only() {
    assert_eq!(unit_scale("m").unwrap(), 1000.0);
    assert_eq!(unit_scale(" MM ").unwrap(), 1.0);
    assert_eq!(unit_scale("cm").unwrap(), 10.0);
    assert_eq!(unit_scale("in").unwrap(), 25.4);
    assert!(
        unit_scale("furlong")
            .unwrap_err()
            .to_string()
            .contains("mm, cm, m")
    );
    let d = dir();
    let p = d.path().join("m.ply");
    write_cloud(&p, &sample_cloud(), WriteFormat::Ply).unwrap();
    let opts = ReadOptions {
        scale: 1000.0,
        ..Default::default()
    };
    let r = read_cloud(&p, &opts).unwrap();
    let c = sample_cloud();
    for (a, b) in c.points().iter().zip(r.cloud.points()) {
        assert!((a * 1000.0 - b).norm() <= 1e-3 * a.coords.norm().max(1.0));
    }
    assert_eq!(r.cloud.normals(), c.normals());
    assert_eq!(r.cloud.scalar("beta"), c.scalar("beta"));
    let bad = ReadOptions {
        scale: 0.0,
        ..Default::default()
    };
    assert!(
        read_cloud(&p, &bad)
            .unwrap_err()
            .to_string()
            .contains("positive")
    );
}

#[test]
fn unknown_extension_and_missing_file() {
    let e = err("cloud.las", b"whatever").to_lowercase();
    assert!(e.contains(".las") && e.contains(".ply"), "{e}");
    let e = read(Path::new("/nonexistent/dir/x.ply")).unwrap_err();
    assert!(matches!(e, IoError::Io { .. }), "{e}");
    assert!(NonFinite::parse("drop").is_ok() && NonFinite::parse("skip").is_err());
}

// ---------------------------------------------------------------- PLY

/// A binary PLY whose vertices carry every numeric type, in either byte order.
fn all_types_ply(big: bool) -> Vec<u8> {
    let enc = if big {
        "binary_big_endian"
    } else {
        "binary_little_endian"
    };
    let mut v = format!(
        "ply\nformat {enc} 1.0\ncomment all types\nobj_info test\nelement vertex 2\n\
         property char a\nproperty uchar b\nproperty short c\nproperty ushort d\n\
         property int e\nproperty uint f\nproperty float x\nproperty double y\n\
         property float32 z\nproperty int8 g\nproperty uint16 h\nproperty float64 k\nend_header\n"
    )
    .into_bytes();
    macro_rules! w {
        ($x:expr) => {
            if big {
                v.extend_from_slice(&$x.to_be_bytes())
            } else {
                v.extend_from_slice(&$x.to_le_bytes())
            }
        };
    }
    for s in [1i32, -1] {
        w!((-5i8 * s as i8));
        w!(200u8);
        w!((-30000i16 * s as i16));
        w!(60000u16);
        w!((-2_000_000_000i32 * s));
        w!(4_000_000_000u32);
        w!((1.5f32 * s as f32));
        w!((-2.25f64 * s as f64));
        w!(1e-3f32);
        w!((7i8 * s as i8));
        w!(65535u16);
        w!(1e10f64);
    }
    v
}

#[test]
fn ply_binary_every_type_both_endians() {
    for big in [false, true] {
        let d = dir();
        let p = put(d.path(), "t.ply", &all_types_ply(big));
        let r = read(&p).unwrap();
        let c = &r.cloud;
        assert_eq!(c.len(), 2);
        assert_eq!(c.points()[0], Point3::new(1.5, -2.25, 1e-3));
        assert_eq!(c.points()[1], Point3::new(-1.5, 2.25, 1e-3));
        assert_eq!(c.scalar("a").unwrap(), &[-5.0, 5.0]);
        assert_eq!(c.scalar("b").unwrap(), &[200.0, 200.0]);
        assert_eq!(c.scalar("c").unwrap(), &[-30000.0, 30000.0]);
        assert_eq!(c.scalar("d").unwrap(), &[60000.0, 60000.0]);
        assert_eq!(c.scalar("e").unwrap(), &[-2e9, 2e9]);
        assert_eq!(c.scalar("f").unwrap(), &[4e9, 4e9]);
        assert_eq!(c.scalar("g").unwrap(), &[7.0, -7.0]);
        assert_eq!(c.scalar("h").unwrap(), &[65535.0, 65535.0]);
        assert_eq!(c.scalar("k").unwrap(), &[1e10, 1e10]);
        let want = if big {
            "binary_big_endian"
        } else {
            "binary_little_endian"
        };
        assert!(r.format.contains(want), "{}", r.format);
    }
}

/// Faces and a camera *before* the vertices, with list properties, must be skipped by size.
#[test]
fn ply_elements_before_vertices_are_skipped_ascii_and_binary() {
    let ascii = b"ply\nformat ascii 1.0\nelement face 2\nproperty list uchar int vertex_indices\n\
        property uchar flags\nelement camera 1\nproperty float f\nelement vertex 2\n\
        property float x\nproperty float y\nproperty float z\nend_header\n\
        3 0 1 2 7\n4 0 1 2 3 9\n\n500\n1 2 3\n4 5 6\n";
    let d = dir();
    let r = read(&put(d.path(), "a.ply", ascii)).unwrap();
    assert_eq!(
        r.cloud.points(),
        &[Point3::new(1.0, 2.0, 3.0), Point3::new(4.0, 5.0, 6.0)]
    );
    assert!(
        r.ignored.iter().any(|s| s.contains("face")),
        "{:?}",
        r.ignored
    );

    let mut bin = b"ply\nformat binary_big_endian 1.0\nelement face 2\n\
        property list uchar int vertex_indices\nproperty ushort flags\nelement vertex 2\n\
        property float x\nproperty float y\nproperty float z\nelement edge 1\n\
        property int a\nend_header\n"
        .to_vec();
    for face in [&[0i32, 1, 2][..], &[3, 2, 1, 0]] {
        bin.push(face.len() as u8);
        face.iter()
            .for_each(|i| bin.extend_from_slice(&i.to_be_bytes()));
        bin.extend_from_slice(&7u16.to_be_bytes());
    }
    for v in [1.0f32, 2.0, 3.0, 4.0, 5.0, 6.0] {
        bin.extend_from_slice(&v.to_be_bytes());
    }
    // Without the trailing `edge` element the file is truncated.
    let e = read(&put(d.path(), "cut.ply", &bin))
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("`edge` records") && e.contains("truncated"),
        "{e}"
    );
    bin.extend_from_slice(&9i32.to_be_bytes());
    let r = read(&put(d.path(), "b.ply", &bin)).unwrap();
    assert_eq!(
        r.cloud.points(),
        &[Point3::new(1.0, 2.0, 3.0), Point3::new(4.0, 5.0, 6.0)]
    );
    // A stray byte at the end is tolerated and reported; one per vertex is a lying header.
    bin.push(b'\n');
    let r = read(&put(d.path(), "c.ply", &bin)).unwrap();
    assert!(
        r.ignored.iter().any(|s| s == "1 trailing bytes"),
        "{:?}",
        r.ignored
    );
    bin.push(b'\n');
    let e = read(&put(d.path(), "d.ply", &bin)).unwrap_err().to_string();
    assert!(e.contains("does not describe the data"), "{e}");
}

#[test]
fn ply_list_property_inside_the_vertex_element() {
    let mut bin = b"ply\nformat binary_little_endian 1.0\nelement vertex 2\nproperty float x\n\
        property list uchar float extra\nproperty float y\nproperty float z\nend_header\n"
        .to_vec();
    for (x, list) in [(1.0f32, &[9.0f32, 9.0][..]), (4.0, &[])] {
        bin.extend_from_slice(&x.to_le_bytes());
        bin.push(list.len() as u8);
        list.iter()
            .for_each(|v| bin.extend_from_slice(&v.to_le_bytes()));
        bin.extend_from_slice(&(x + 1.0).to_le_bytes());
        bin.extend_from_slice(&(x + 2.0).to_le_bytes());
    }
    let d = dir();
    let r = read(&put(d.path(), "l.ply", &bin)).unwrap();
    assert_eq!(
        r.cloud.points(),
        &[Point3::new(1.0, 2.0, 3.0), Point3::new(4.0, 5.0, 6.0)]
    );
    assert!(r.ignored.iter().any(|s| s == "extra"), "{:?}", r.ignored);
    let ascii = b"ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\n\
        property list uchar float extra\nproperty float y\nproperty float z\nend_header\n\
        1 2 9 9 2 3\n4 0 5 6\n";
    let r = read(&put(d.path(), "l2.ply", ascii)).unwrap();
    assert_eq!(r.cloud.points()[1], Point3::new(4.0, 5.0, 6.0));
}

#[test]
fn ply_colour_conventions() {
    let d = dir();
    let f = b"ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nproperty float y\n\
        property float z\nproperty float red\nproperty float green\nproperty float blue\n\
        property uchar alpha\nend_header\n0 0 0 1 0.5 0 255\n1 1 1 0 0.25 2 0\n";
    let r = read(&put(d.path(), "c.ply", f)).unwrap();
    assert_eq!(r.cloud.colors().unwrap(), &[[255, 128, 0], [0, 64, 255]]);
    assert_eq!(r.cloud.scalar("alpha").unwrap(), &[255.0, 0.0]);
    let f = b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\n\
        property float z\nproperty ushort red\nproperty ushort green\nproperty ushort blue\n\
        end_header\n0 0 0 65535 0 32896\n";
    let r = read(&put(d.path(), "w.ply", f)).unwrap();
    assert_eq!(r.cloud.colors().unwrap(), &[[255, 0, 128]]);
}

#[test]
fn ply_bad_headers() {
    let e = err("e.ply", b"");
    assert!(e.contains("empty file"), "{e}");
    let e = err("n.ply", b"PLY?\nformat ascii 1.0\n");
    assert!(e.contains("line 1") && e.contains("`ply`"), "{e}");
    let e = err(
        "t.ply",
        b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float128 x\nend_header\n",
    );
    assert!(
        e.contains("line 4") && e.contains("float128") && e.contains("uchar"),
        "{e}"
    );
    let e = err("z.ply", b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nend_header\n1 2\n");
    assert!(
        e.contains("x, y and z") && e.contains("properties x y"),
        "{e}"
    );
    let e = err(
        "h.ply",
        b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\n",
    );
    assert!(
        e.contains("end_header") && e.contains("end of the file"),
        "{e}"
    );
    let e = err(
        "f.ply",
        b"ply\nformat binary_middle_endian 1.0\nend_header\n",
    );
    assert!(
        e.contains("line 2") && e.contains("binary_middle_endian"),
        "{e}"
    );
    let e = err(
        "c.ply",
        b"ply\nformat ascii 1.0\nelement vertex many\nend_header\n",
    );
    assert!(e.contains("line 3") && e.contains("`many`"), "{e}");
    let e = err("v.ply", b"ply\nformat ascii 1.0\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n3 0 1 2\n");
    assert!(e.contains("vertex") && e.contains("face"), "{e}");
    let e = err(
        "l.ply",
        b"ply\nformat ascii 1.0\nelement vertex 1\nproperty list float int q\nend_header\n",
    );
    assert!(e.contains("integer list count"), "{e}");
}

#[test]
fn ply_ascii_bad_data() {
    let head = "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nend_header\n";
    let e = err(
        "g.ply",
        format!("{head}1 2 3\n4 five 6\n7 8 9\n").as_bytes(),
    );
    assert!(
        e.contains("line 9") && e.contains("`five`") && e.contains("`y`"),
        "{e}"
    );
    let e = err("s.ply", format!("{head}1 2 3\n4 5\n7 8 9\n").as_bytes());
    assert!(e.contains("line 9") && e.contains("`z`"), "{e}");
    let e = err("x.ply", format!("{head}1 2 3\n4 5 6 7\n7 8 9\n").as_bytes());
    assert!(
        e.contains("line 9") && e.contains("3 values") && e.contains("`7`"),
        "{e}"
    );
    // A lying count: three vertices declared, two present.
    let e = err("short.ply", format!("{head}1 2 3\n4 5 6\n").as_bytes());
    assert!(
        e.contains("3 vertex lines") && e.contains("2 before the end"),
        "{e}"
    );
    // More lines than declared when the vertex element is last.
    let e = err(
        "long.ply",
        format!("{head}1 2 3\n4 5 6\n7 8 9\n10 11 12\n").as_bytes(),
    );
    assert!(e.contains("line 11") && e.contains("`10 11 12`"), "{e}");
    // Element before the vertices is short.
    let e = err("face.ply", b"ply\nformat ascii 1.0\nelement face 5\nproperty list uchar int i\nelement vertex 1\nproperty float x\nproperty float y\nproperty float z\nend_header\n3 0 1 2\n");
    assert!(e.contains("5 lines of element `face`"), "{e}");
}

#[test]
fn ply_binary_truncated_and_lying_headers() {
    let mut f = b"ply\nformat binary_little_endian 1.0\nelement vertex 1000\nproperty float x\nproperty float y\nproperty float z\nend_header\n".to_vec();
    let body = f.len();
    f.extend(std::iter::repeat_n(0u8, 12 * 10 + 5));
    let e = err("t.ply", &f);
    assert!(
        e.contains("1000 `vertex` records of 12 bytes")
            && e.contains("vertex 10")
            && e.contains(&format!("byte {}", f.len())),
        "{e}"
    );
    assert!(e.contains(&format!("after byte {body}")), "{e}");
    // An absurd count must not allocate: it is refused by size.
    let huge = b"ply\nformat binary_little_endian 1.0\nelement vertex 18446744073709551615\nproperty double x\nproperty double y\nproperty double z\nend_header\n";
    let e = err("huge.ply", huge);
    assert!(e.contains("truncated"), "{e}");
    // A face list whose length runs past the end of the file.
    let mut g = b"ply\nformat binary_little_endian 1.0\nelement face 1\nproperty list uchar int i\nelement vertex 1\nproperty float x\nproperty float y\nproperty float z\nend_header\n".to_vec();
    g.push(200);
    g.extend_from_slice(&[0u8; 16]);
    let e = err("list.ply", &g);
    assert!(e.contains("face 0") && e.contains("end of the file"), "{e}");
    // A negative list length.
    let mut h = b"ply\nformat binary_little_endian 1.0\nelement face 1\nproperty list char int i\nelement vertex 0\nproperty float x\nproperty float y\nproperty float z\nend_header\n".to_vec();
    h.push((-3i8) as u8);
    let e = err("neg.ply", &h);
    assert!(e.contains("list length") && e.contains("-3"), "{e}");
}

#[test]
fn ply_non_finite_points_are_dropped_or_refused_with_their_place() {
    let head = "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nend_header\n";
    let body = format!("{head}1 2 3\nnan 0 0\n4 inf 6\n");
    let d = dir();
    let p = put(d.path(), "n.ply", body.as_bytes());
    let r = read(&p).unwrap();
    assert_eq!(r.cloud.len(), 1);
    assert_eq!(r.dropped_non_finite, 2);
    let fail = ReadOptions {
        non_finite: NonFinite::Fail,
        ..Default::default()
    };
    let e = read_cloud(&p, &fail).unwrap_err().to_string();
    assert!(
        e.contains("line 9") && e.contains("finite") && e.contains("NaN"),
        "{e}"
    );

    let mut bin = b"ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nend_header\n".to_vec();
    let body = bin.len();
    for v in [0.0f32, 0.0, 0.0, 1.0, 1.0, 1.0, 2.0, f32::NEG_INFINITY, 2.0] {
        bin.extend_from_slice(&v.to_le_bytes());
    }
    let p = put(d.path(), "n2.ply", &bin);
    assert_eq!(read(&p).unwrap().dropped_non_finite, 1);
    let e = read_cloud(&p, &fail).unwrap_err().to_string();
    assert!(
        e.contains("vertex 2") && e.contains(&format!("byte {}", body + 24)),
        "{e}"
    );
}

// ---------------------------------------------------------------- PCD

#[test]
fn pcd_old_headers_and_packed_float_rgb() {
    // v0.5-style: COLUMNS, no TYPE (float), no COUNT, no POINTS; rgb as a float whose bits
    // are 0xFF112233 (a NaN: PCL's alpha 255), written by PCL's ascii writer as an integer.
    let f =
        b"# .PCD v.5\nVERSION .5\nCOLUMNS x y z rgb\nSIZE 4 4 4 4\nWIDTH 2\nHEIGHT 1\nDATA ascii\n\
        1 2 3 4279312947\n4 5 6 4279312947\n";
    let d = dir();
    let r = read(&put(d.path(), "old.pcd", f)).unwrap();
    assert_eq!(r.cloud.len(), 2);
    assert_eq!(r.cloud.colors().unwrap(), &[[0x11, 0x22, 0x33]; 2]);
    // The same colour as raw float bits in binary.
    let mut b = b"VERSION 0.7\nFIELDS x y z rgb\nSIZE 4 4 4 4\nTYPE F F F F\nCOUNT 1 1 1 1\nWIDTH 1\nHEIGHT 1\nPOINTS 1\nDATA binary\n".to_vec();
    for v in [1.0f32, 2.0, 3.0, f32::from_bits(0xff11_2233)] {
        b.extend_from_slice(&v.to_le_bytes());
    }
    let r = read(&put(d.path(), "f.pcd", &b)).unwrap();
    assert_eq!(r.cloud.colors().unwrap(), &[[0x11, 0x22, 0x33]]);
}

#[test]
fn pcd_every_type_and_multi_count_fields() {
    let mut b = b"VERSION 0.7\nFIELDS a x b y c z hist d e\nSIZE 1 8 2 4 4 4 4 8 8\nTYPE I F U F I F F U I\nCOUNT 1 1 1 1 1 1 3 1 1\nWIDTH 1\nHEIGHT 1\nPOINTS 1\nDATA binary\n".to_vec();
    b.push((-3i8) as u8);
    b.extend_from_slice(&1.5f64.to_le_bytes());
    b.extend_from_slice(&65000u16.to_le_bytes());
    b.extend_from_slice(&2.5f32.to_le_bytes());
    b.extend_from_slice(&(-70000i32).to_le_bytes());
    b.extend_from_slice(&3.5f32.to_le_bytes());
    for h in [1.0f32, 2.0, 3.0] {
        b.extend_from_slice(&h.to_le_bytes());
    }
    b.extend_from_slice(&(1u64 << 40).to_le_bytes());
    b.extend_from_slice(&(-5i64).to_le_bytes());
    let d = dir();
    let r = read(&put(d.path(), "t.pcd", &b)).unwrap();
    let c = &r.cloud;
    assert_eq!(c.points(), &[Point3::new(1.5, 2.5, 3.5)]);
    assert_eq!(c.scalar("a").unwrap(), &[-3.0]);
    assert_eq!(c.scalar("b").unwrap(), &[65000.0]);
    assert_eq!(c.scalar("c").unwrap(), &[-70000.0]);
    assert_eq!(c.scalar("d").unwrap(), &[(1u64 << 40) as f32]);
    assert_eq!(c.scalar("e").unwrap(), &[-5.0]);
    assert!(c.scalar("hist").is_none());
    assert_eq!(r.ignored, vec!["hist[3]"]);
}

#[test]
fn pcd_organised_nan_points_are_dropped_and_counted() {
    let mut f = String::from(
        "VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 4\nHEIGHT 3\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS 12\nDATA ascii\n",
    );
    for i in 0..12 {
        if i % 4 == 1 {
            f += "nan nan nan\n";
        } else {
            f += &format!("{i} 0 1\n");
        }
    }
    let d = dir();
    let p = put(d.path(), "o.pcd", f.as_bytes());
    let r = read(&p).unwrap();
    assert_eq!(r.cloud.len(), 9);
    assert_eq!(r.dropped_non_finite, 3);
    assert!(r.format.contains("organised 4×3"), "{}", r.format);
    let c = read(&p).unwrap().cloud;
    write_cloud(d.path().join("o2.pcd"), &c, WriteFormat::PcdCompressed).unwrap();
    let fail = ReadOptions {
        non_finite: NonFinite::Fail,
        ..Default::default()
    };
    let e = read_cloud(&p, &fail).unwrap_err().to_string();
    assert!(e.contains("line 12"), "{e}");
}

#[test]
fn pcd_bad_headers() {
    let e = err("e.pcd", b"");
    assert!(e.contains("empty file"), "{e}");
    let e = err(
        "d.pcd",
        b"VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 1\n",
    );
    assert!(e.contains("DATA") && e.contains("end of the file"), "{e}");
    let e = err(
        "s.pcd",
        b"FIELDS x y z\nSIZE 4 4\nTYPE F F F\nWIDTH 1\nDATA ascii\n1 2 3\n",
    );
    assert!(
        e.contains("line 2") && e.contains("3 SIZE values") && e.contains("found 2"),
        "{e}"
    );
    let e = err(
        "h.pcd",
        b"FIELDS x y z\nSIZE 4 4 2\nTYPE F F F\nWIDTH 1\nDATA ascii\n1 2 3\n",
    );
    assert!(
        e.contains("line 3") && e.contains("`z`") && e.contains("TYPE F SIZE 2"),
        "{e}"
    );
    let e = err(
        "t.pcd",
        b"FIELDS x y z\nSIZE 4 4 4\nTYPE F F Q\nWIDTH 1\nDATA ascii\n1 2 3\n",
    );
    assert!(e.contains("line 3") && e.contains("`Q`"), "{e}");
    let e = err(
        "m.pcd",
        b"FIELDS x y intensity\nSIZE 4 4 4\nTYPE F F F\nWIDTH 1\nDATA ascii\n1 2 3\n",
    );
    assert!(
        e.contains("x, y and z") && e.contains("FIELDS x y intensity"),
        "{e}"
    );
    let e = err("k.pcd", b"FIELDS x y z\nSIZE 4 4 4\nWIDTH 1\nDATA zipped\n");
    assert!(e.contains("line 4") && e.contains("`zipped`"), "{e}");
    let e = err("g.pcd", b"hello world\n");
    assert!(e.contains("line 1") && e.contains("`hello world`"), "{e}");
}

#[test]
fn pcd_bad_data() {
    let head = "FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 3\nHEIGHT 1\nPOINTS 3\n";
    let e = err(
        "g.pcd",
        format!("{head}DATA ascii\n1 2 3\n1 2 zz\n1 2 3\n").as_bytes(),
    );
    assert!(e.contains("line 10") && e.contains("`zz`"), "{e}");
    let e = err("short.pcd", format!("{head}DATA ascii\n1 2 3\n").as_bytes());
    assert!(e.contains("3 point lines") && e.contains("1 before"), "{e}");
    let e = err(
        "long.pcd",
        format!("{head}DATA ascii\n1 2 3\n1 2 3\n1 2 3\n4 4 4\n").as_bytes(),
    );
    assert!(e.contains("line 12") && e.contains("`4 4 4`"), "{e}");
    let mut b = format!("{head}DATA binary\n").into_bytes();
    let body = b.len();
    b.extend_from_slice(&[0u8; 30]);
    let e = err("t.pcd", &b);
    assert!(
        e.contains("point 2")
            && e.contains(&format!("after byte {body}"))
            && e.contains("30 bytes"),
        "{e}"
    );
    // Compressed: missing sizes, lying sizes, truncated and corrupt streams.
    let e = err(
        "c0.pcd",
        format!("{head}DATA binary_compressed\n\x01").as_bytes(),
    );
    assert!(e.contains("two 4-byte sizes"), "{e}");
    let mut c = format!("{head}DATA binary_compressed\n").into_bytes();
    c.extend_from_slice(&10u32.to_le_bytes());
    c.extend_from_slice(&35u32.to_le_bytes());
    let e = err("c1.pcd", &c);
    assert!(
        e.contains("36 bytes uncompressed") && e.contains("35 bytes"),
        "{e}"
    );
    let soa = [0u8; 36];
    let packed = lzf::compress(&soa);
    let mut c = format!("{head}DATA binary_compressed\n").into_bytes();
    c.extend_from_slice(&(packed.len() as u32 + 5).to_le_bytes());
    c.extend_from_slice(&36u32.to_le_bytes());
    c.extend_from_slice(&packed);
    let e = err("c2.pcd", &c);
    assert!(e.contains("truncated"), "{e}");
    let mut c = format!("{head}DATA binary_compressed\n").into_bytes();
    c.extend_from_slice(&3u32.to_le_bytes());
    c.extend_from_slice(&36u32.to_le_bytes());
    c.extend_from_slice(&[0xe0, 0xff, 0x00]);
    let e = err("c3.pcd", &c);
    assert!(e.contains("LZF") && e.contains("refers"), "{e}");
    // A header promising 4 GB from 8 bytes of stream is refused before allocating.
    let big = "FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 357913941\nPOINTS 357913941\nDATA binary_compressed\n";
    let mut c = big.as_bytes().to_vec();
    c.extend_from_slice(&8u32.to_le_bytes());
    c.extend_from_slice(&(357913941u32 * 12).to_le_bytes());
    c.extend_from_slice(&[0u8; 8]);
    let e = err("c4.pcd", &c);
    assert!(e.contains("LZF can reach"), "{e}");
}

// ---------------------------------------------------------------- XYZ / CSV / PTS

#[test]
fn text_variants() {
    let d = dir();
    let r = read(&put(
        d.path(),
        "a.xyz",
        b"# scan\n1 2 3\n\n4 5 6 # a comment\n",
    ))
    .unwrap();
    assert_eq!(
        r.cloud.points(),
        &[Point3::new(1.0, 2.0, 3.0), Point3::new(4.0, 5.0, 6.0)]
    );
    let r = read(&put(
        d.path(),
        "b.csv",
        b"X,Y,Z,Intensity\r\n1,2,3,0.5\r\n4,5,6,0.25\r\n",
    ))
    .unwrap();
    assert_eq!(r.cloud.scalar("intensity").unwrap(), &[0.5, 0.25]);
    let r = read(&put(d.path(), "c.txt", b"//X,Y,Z,R,G,B\n1;2;3;255;0;10\n")).unwrap();
    assert_eq!(r.cloud.colors().unwrap(), &[[255, 0, 10]]);
    let r = read(&put(
        d.path(),
        "d.xyz",
        b"x y z nx ny nz r g b\n0 0 0 0 0 1 0.5 1 0\n",
    ))
    .unwrap();
    assert_eq!(r.cloud.normals().unwrap(), &[Vector3::z()]);
    assert_eq!(r.cloud.colors().unwrap(), &[[128, 255, 0]]);
    let r = read(&put(
        d.path(),
        "e.pts",
        b"2\n1 2 3 -120 10 20 30\n4 5 6 7 1 2 3\n",
    ))
    .unwrap();
    assert_eq!(r.cloud.scalar("intensity").unwrap(), &[-120.0, 7.0]);
    assert_eq!(r.cloud.colors().unwrap(), &[[10, 20, 30], [1, 2, 3]]);
    let r = read(&put(d.path(), "f.xyz", b"1 2 3 4 5\n")).unwrap();
    assert_eq!(r.cloud.scalar("col5").unwrap(), &[5.0]);
    let r = read(&put(d.path(), "g.xyzrgb", b"1 2 3 1 1 1\n")).unwrap();
    assert_eq!(r.cloud.colors().unwrap(), &[[255, 255, 255]]);
}

#[test]
fn text_errors() {
    let e = err("e.xyz", b"");
    assert!(e.contains("empty file"), "{e}");
    let e = err("c.xyz", b"# only\n# comments\n");
    assert!(e.contains("no data lines"), "{e}");
    let e = err("g.xyz", b"1 2 3\n4 5 6\n7 x 9\n");
    assert!(e.contains("line 3") && e.contains("`x`"), "{e}");
    let e = err("s.xyz", b"1 2 3\n4 5\n");
    assert!(e.contains("line 2") && e.contains("3 values"), "{e}");
    let e = err("l.xyz", b"1 2 3\n4 5 6 7\n");
    assert!(e.contains("line 2") && e.contains("`7`"), "{e}");
    let e = err("h.csv", b"a,b,c\n1,2,3\n");
    assert!(e.contains("line 1") && e.contains("x, y and z"), "{e}");
    let e = err("two.xyz", b"1 2\n");
    assert!(e.contains("at least 3 values"), "{e}");
    let d = dir();
    let p = put(d.path(), "n.xyz", b"1 2 3\nnan 1 1\n1 -inf 1\n");
    assert_eq!(read(&p).unwrap().dropped_non_finite, 2);
    let fail = ReadOptions {
        non_finite: NonFinite::Fail,
        ..Default::default()
    };
    let e = read_cloud(&p, &fail).unwrap_err().to_string();
    assert!(e.contains("line 2"), "{e}");
}

/// Every prefix of every format's file must give an error or a cloud, never a panic; and
/// flipping bytes must not panic either.
#[test]
fn truncations_and_corruptions_never_panic() {
    let c = sample_cloud();
    let d = dir();
    for (ext, fmt) in [
        ("ply", WriteFormat::Ply),
        ("ply", WriteFormat::PlyAscii),
        ("pcd", WriteFormat::Pcd),
        ("pcd", WriteFormat::PcdCompressed),
        ("pcd", WriteFormat::PcdAscii),
        ("xyz", WriteFormat::Xyz),
    ] {
        let bytes = encode(&c, fmt);
        let kind = Kind::of(Path::new(&format!("x.{ext}"))).unwrap();
        let step = (bytes.len() / 300).max(1);
        for cut in (0..bytes.len()).step_by(step) {
            let _ = read_bytes(&bytes[..cut], kind, &ReadOptions::default());
        }
        let mut g = crate::rng::SplitMix64(0x9e37_79b9);
        for _ in 0..200 {
            let mut b = bytes.clone();
            for _ in 0..4 {
                let i = g.below(b.len());
                b[i] = g.next_u64() as u8;
            }
            let _ = read_bytes(&b, kind, &ReadOptions::default());
        }
        // A whole file must of course read.
        let p = d.path().join(format!("ok.{ext}"));
        std::fs::write(&p, &bytes).unwrap();
        assert_eq!(read(&p).unwrap().cloud.len(), c.len());
    }
}

#[test]
fn fused_position_decoding_matches_the_per_property_columns() {
    // x y z as consecutive floats take the fused pass; in the order y x z they are decoded
    // one property at a time. Both must give the same points, in either byte order and with
    // a unit scale or not, PLY and PCD alike.
    let pts = [
        [1.5f32, -2.25, 3.0],
        [1e7, -0.0, f32::MIN_POSITIVE],
        [0.1, f32::NAN, 0.3],
        [-4.0, 5.0, -6.5],
    ];
    let names = ["x", "y", "z"];
    let body = |order: [usize; 3], big: bool| {
        let mut b = Vec::new();
        for p in &pts {
            let mut put = |v: f32| {
                b.extend_from_slice(&if big {
                    v.to_be_bytes()
                } else {
                    v.to_le_bytes()
                })
            };
            put(7.0);
            for &a in &order {
                put(p[a]);
            }
            b.push(9);
        }
        b
    };
    let ply = |order: [usize; 3], big: bool| {
        let enc = if big { "big" } else { "little" };
        let mut h = format!(
            "ply\nformat binary_{enc}_endian 1.0\nelement vertex {}\nproperty float a\n",
            pts.len()
        );
        for &a in &order {
            h += &format!("property float {}\n", names[a]);
        }
        h += "property uchar k\nend_header\n";
        let mut f = h.into_bytes();
        f.extend(body(order, big));
        f
    };
    let pcd = |order: [usize; 3]| {
        let f: Vec<&str> = order.iter().map(|&a| names[a]).collect();
        let mut h = format!(
            "VERSION 0.7\nFIELDS a {} k\nSIZE 4 4 4 4 1\nTYPE F F F F U\nCOUNT 1 1 1 1 1\n\
             WIDTH {n}\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {n}\nDATA binary\n",
            f.join(" "),
            n = pts.len()
        )
        .into_bytes();
        h.extend(body(order, false));
        h
    };
    for scale in [1.0, 1000.0] {
        let opts = ReadOptions {
            scale,
            ..Default::default()
        };
        let rd = |b: &[u8], kind| match read_bytes(b, kind, &opts) {
            Ok(r) => r,
            Err(_) => panic!("read failed"),
        };
        let want: Vec<Point3<f32>> = [0, 1, 3]
            .iter()
            .map(|&i| pts[i].map(|v| (f64::from(v) * scale) as f32).into())
            .collect();
        let mut files = vec![(pcd([0, 1, 2]), Kind::Pcd), (pcd([1, 0, 2]), Kind::Pcd)];
        for big in [false, true] {
            files.push((ply([0, 1, 2], big), Kind::Ply));
            files.push((ply([1, 0, 2], big), Kind::Ply));
        }
        for (f, kind) in &files {
            let r = rd(f, *kind);
            assert_eq!(r.cloud.points(), &want[..], "{kind:?} scale {scale}");
            assert_eq!(r.dropped_non_finite, 1);
            assert_eq!(r.cloud.scalar("a"), Some(&[7.0f32; 3][..]));
            assert_eq!(r.cloud.scalar("k"), Some(&[9.0f32; 3][..]));
        }
    }
}

// --- Issue 15: inputs that try to break the readers --------------------------------------

#[test]
fn lzf_with_a_lying_output_size_allocates_nothing_up_front() {
    // Before: `vec![0; out_len]` first, so a header declaring 1 TiB aborted the process.
    let e = lzf::decompress(&[0xff; 64], 1 << 40).unwrap_err();
    assert!(e.msg.contains("match"), "{e}");
    let e = lzf::decompress(&[3, b'a', b'b', b'c', b'd'], usize::MAX).unwrap_err();
    assert!(e.msg.contains("expands to 4 bytes"), "{e}");
}

#[test]
fn pcd_compressed_block_declaring_gigabytes_of_garbage_is_an_error_not_an_abort() {
    // The fuzzer's bomb, scaled down: POINTS 357913941 of 12 bytes = 4,294,967,292 bytes
    // declared, and a compressed block large enough to pass the LZF expansion-ratio check.
    let mut f = b"VERSION .7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 357913941\nHEIGHT 1\nPOINTS 357913941\nDATA binary_compressed\n".to_vec();
    let csize = 43_000_000u32;
    f.extend_from_slice(&csize.to_le_bytes());
    f.extend_from_slice(&4_294_967_292u32.to_le_bytes());
    f.resize(f.len() + csize as usize, 0xff);
    let e = err("bomb.pcd", &f);
    assert!(
        e.contains("valid LZF stream") || e.contains("memory budget"),
        "{e}"
    );
}

#[test]
fn headers_with_a_hundred_thousand_properties_parse_in_linear_time() {
    // Before: every scalar name was compared with every earlier one (9.5 s for 100,000
    // PLY properties, 8.8 s for a PCD with 100,003 fields). Not timed here; the speed is in
    // BENCHMARKS.md, this checks the result.
    let n = 100_000;
    let mut ply = String::from(
        "ply\nformat binary_little_endian 1.0\nelement vertex 1\nproperty double x\nproperty double y\nproperty double z\n",
    );
    for i in 0..n {
        ply.push_str(&format!("property double p{i}\n"));
    }
    ply.push_str("end_header\n");
    let e = err("props.ply", ply.as_bytes()); // no data: refused, after the whole header
    assert!(e.contains("vertex"), "{e}");

    let names: Vec<String> = ["x", "y", "z"]
        .iter()
        .map(|s| s.to_string())
        .chain((0..n).map(|i| format!("f{i}")))
        .collect();
    let k = names.len();
    let pcd = format!(
        "VERSION .7\nFIELDS {}\nSIZE {}\nTYPE {}\nCOUNT {}\nWIDTH 1\nHEIGHT 1\nPOINTS 1\nDATA ascii\n{}\n",
        names.join(" "),
        vec!["4"; k].join(" "),
        vec!["F"; k].join(" "),
        vec!["1"; k].join(" "),
        vec!["1"; k].join(" ")
    );
    let d = dir();
    let r = read(&put(d.path(), "fields.pcd", pcd.as_bytes())).unwrap();
    assert_eq!(r.cloud.len(), 1);
    assert_eq!(r.cloud.scalars().len(), n);

    // A valid 2-vertex binary PLY with 12,500 properties (before: the attribute map was
    // copied once per scalar, over 10 s).
    let k = 12_500;
    let mut h = String::from(
        "ply\nformat binary_little_endian 1.0\nelement vertex 2\nproperty float x\nproperty float y\nproperty float z\n",
    );
    for i in 3..k {
        h.push_str(&format!("property float p{i}\n"));
    }
    h.push_str("end_header\n");
    let mut f = h.into_bytes();
    for v in 0..2 * k {
        f.extend_from_slice(&(v as f32).to_le_bytes());
    }
    let r = read(&put(d.path(), "wide.ply", &f)).unwrap();
    assert_eq!(r.cloud.len(), 2);
    assert_eq!(r.cloud.scalars().len(), k - 3);
    assert_eq!(r.cloud.scalar("p3").unwrap(), &[3.0, (k + 3) as f32]);
}

#[test]
fn absurd_coordinates_are_refused_with_the_file_and_the_point() {
    // Before: read fine, then a stage failed ("coordinates up to 3.4e38 mm along x") with
    // neither file nor point named.
    let e = err("big.xyz", b"1 2 3\n4 5 6\n3.4e38 0 0\n");
    assert!(e.contains("point 2") && e.contains("1e12 mm"), "{e}");
    // metres scaled to mm count after scaling; NaN/inf stay the non-finite policy's
    let d = dir();
    let p = put(d.path(), "m.xyz", b"1 2 3\n2e9 0 0\n");
    let opts = ReadOptions {
        scale: 1000.0,
        ..ReadOptions::default()
    };
    assert!(read_cloud(&p, &opts).is_err());
    assert!(read_cloud(&p, &ReadOptions::default()).is_ok());
    assert_eq!(
        read(&put(d.path(), "n.xyz", b"1 2 3\nnan 0 0\ninf 1 1\n"))
            .unwrap()
            .dropped_non_finite,
        2
    );
}

#[test]
fn pcd_count_so_large_that_the_record_size_overflows_is_refused() {
    // Found by the fuzz harness: COUNT 2^64−1 made SIZE × COUNT overflow (a panic in debug
    // builds, a wrapped record size in release).
    for count in ["18446744073709551615", "4611686018427387904", "100000"] {
        let f = format!(
            "VERSION .7\nFIELDS x y z h\nSIZE 4 4 4 8\nTYPE F F F F\nCOUNT 1 1 1 {count}\nWIDTH 1\nPOINTS 1\nDATA binary\n0000000000000000"
        );
        let e = err("count.pcd", f.as_bytes());
        assert!(
            e.contains("line 5") && e.contains("COUNT no larger than the file"),
            "{e}"
        );
    }
}

#[test]
fn fault_messages_quote_at_most_a_clipped_slice_of_the_file() {
    // A PCD whose 20,000 field names (none of them x) are all listed back in the message.
    let names: Vec<String> = (0..20_000).map(|i| format!("field{i}")).collect();
    let k = names.len();
    let f = format!(
        "VERSION .7\nFIELDS {}\nSIZE {}\nTYPE {}\nWIDTH 1\nPOINTS 0\nDATA ascii\n",
        names.join(" "),
        vec!["4"; k].join(" "),
        vec!["F"; k].join(" ")
    );
    let e = err("names.pcd", f.as_bytes());
    assert!(e.len() < 9000, "{} bytes", e.len());
    assert!(e.contains("bytes in all"), "{e}");
}
