//! Loading plugins for real: the Rust example plugin (as `cargo test` builds it), C plugins
//! compiled here with `cc` against `core/include/seamflow_plugin.h` (clouds, a polyline
//! smoother with a metrics output, a frozen version-1 library), and the refusals.

use std::collections::BTreeMap;
use std::env::consts::{DLL_PREFIX, DLL_SUFFIX};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::{Arc, OnceLock};

use nalgebra::{Point3, Vector3};
use seamflow_core::plugin::abi::{
    SF_ABI_VERSION, SF_DTYPE_F32, SF_DTYPE_F64, SF_DTYPE_U8, SF_DTYPE_U32, SF_ENTRY_SYMBOL, SF_ERR,
    SF_OK, SF_STAGE_THREAD_SAFE, SfColumn, SfError, SfInputs, SfOutput, SfPluginDecl, SfPortValues,
    SfStageDecl, SfValue,
};
use seamflow_core::plugin::api::{CORE_VERSION, RUSTC_VERSION};
use seamflow_core::plugin::{PluginError, load_plugin};
use seamflow_core::registry::{Registry, RegistryError};
use seamflow_core::rng::{Random, SplitMix64};
use seamflow_core::stage::{Inputs, Stage, StageContext};
use seamflow_core::value::{Polyline, PortType};
use seamflow_core::{PointCloud, Value};
use serde_json::{Map, Value as Json, json};

#[path = "common/example_plugins.rs"]
mod example_plugins;

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap()
}

fn tmp() -> PathBuf {
    let d = Path::new(env!("CARGO_TARGET_TMPDIR")).join("plugin-tests");
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// The example plugin and the panicking test plugin (see [`example_plugins`]), found or
/// built once per test run.
fn rust_plugins() -> &'static (PathBuf, PathBuf) {
    static LIBS: OnceLock<(PathBuf, PathBuf)> = OnceLock::new();
    LIBS.get_or_init(|| example_plugins::example_plugins(root()))
}

/// Compile `core/tests/c_plugin/plugin.c` with `defines` into a shared library `name`.
fn c_plugin(name: &str, defines: &[&str]) -> PathBuf {
    c_library("plugin.c", name, defines)
}

/// Compile `core/tests/c_plugin/<source>` with `defines` into a shared library `name`.
fn c_library(source: &str, name: &str, defines: &[&str]) -> PathBuf {
    let out = tmp().join(format!("{DLL_PREFIX}{name}{DLL_SUFFIX}"));
    let mut cmd = Command::new("cc");
    cmd.args([
        "-std=c11", "-Wall", "-Wextra", "-Werror", "-shared", "-fPIC", "-O1",
    ])
    .arg("-I")
    .arg(root().join("core/include"))
    .args(defines.iter().map(|d| format!("-D{d}")))
    .arg(root().join("core/tests/c_plugin").join(source))
    .arg("-o")
    .arg(&out)
    .arg("-lm");
    let o = cmd
        .output()
        .expect("these tests need a C compiler: `cc` (install gcc)");
    assert!(
        o.status.success(),
        "cc failed:\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
    out
}

fn params(v: Json) -> Map<String, Json> {
    v.as_object().unwrap().clone()
}

fn run(stage: &dyn Stage, cloud: PointCloud) -> Result<(PointCloud, StageContext), String> {
    let mut ctx = StageContext::new("node", None);
    let out = stage
        .run(
            &Inputs::new().with("cloud", Value::Cloud(Arc::new(cloud))),
            &mut ctx,
        )
        .map_err(|e| e.to_string())?;
    match out.get("cloud") {
        Some(Value::Cloud(c)) => Ok(((**c).clone(), ctx)),
        other => panic!("no cloud output: {other:?}"),
    }
}

/// Deterministic pseudo-random points in a 10 mm box.
fn random_points(n: usize, seed: u64) -> Vec<Point3<f32>> {
    let mut g = SplitMix64(seed);
    let mut next = move || g.range(0.0, 10.0) as f32;
    (0..n)
        .map(|_| Point3::new(next(), next(), next()))
        .collect()
}

#[test]
fn the_example_plugin_loads_and_computes_the_real_density() {
    let lib = &rust_plugins().0;
    let mut reg = Registry::builtin();
    let info = load_plugin(lib, &mut reg).unwrap();
    assert_eq!(info.name, "seamflow-example-plugin");
    assert_eq!(info.abi_version, SF_ABI_VERSION);
    assert_eq!(info.core_version, CORE_VERSION);
    assert_eq!(info.compiler, RUSTC_VERSION, "same toolchain builds both");
    assert!(info.notes.is_empty(), "{:?}", info.notes);
    assert_eq!(info.stages, ["KnnDensity", "KnnSurfaceVariation"]);
    assert!(info.to_string().contains("KnnDensity"));

    let si = reg.info("KnnDensity").unwrap();
    let abs = std::fs::canonicalize(lib).unwrap();
    assert_eq!(si.origin, abs.display().to_string());
    let k = si.params.iter().find(|p| p.name == "k").unwrap();
    assert_eq!((k.ty.as_str(), &k.default), ("usize", &json!(8)));
    assert_eq!(si.inputs[0].name, "cloud");
    assert_eq!(si.outputs[0].name, "cloud");

    let stage = reg
        .instantiate("KnnDensity", &params(json!({"k": 6})))
        .unwrap();
    // The effective parameters, defaults filled in from the plugin's spec.
    assert_eq!(
        stage.params_json(),
        json!({"k": 6, "dim": 2, "output": "density"})
    );
    assert_eq!(stage.stage_name(), "KnnDensity");

    let pts = random_points(500, 3);
    let keep: Vec<f32> = (0..pts.len()).map(|i| i as f32).collect();
    let normals = vec![Vector3::z(); pts.len()];
    let cloud = PointCloud::from_points(pts.clone())
        .with_scalar("keep", keep.clone())
        .unwrap()
        .with_normals(normals)
        .unwrap();
    let (out, ctx) = run(&*stage, cloud.clone()).unwrap();
    // The contract: positions and attributes kept, the scalar added.
    assert!(std::ptr::eq(out.points().as_ptr(), cloud.points().as_ptr()));
    assert_eq!(out.scalar("keep").unwrap(), &keep[..]);
    assert!(out.normals().is_some());
    let got = out.scalar("density").unwrap();
    for (i, p) in pts.iter().enumerate() {
        let mut d: Vec<f64> = pts
            .iter()
            .map(|q| f64::from((p - q).norm_squared()))
            .collect();
        d.sort_by(f64::total_cmp);
        let want = 6.0 / (std::f64::consts::PI * d[6]);
        assert!(
            (f64::from(got[i]) - want).abs() <= 1e-4 * want,
            "point {i}: {} vs {want}",
            got[i]
        );
    }
    let mean = ctx.log().metrics.get("density_mean").unwrap();
    let want_mean = got.iter().map(|&d| f64::from(d)).sum::<f64>() / got.len() as f64;
    assert!((mean - want_mean).abs() < 1e-6 * want_mean);

    // The second stage, writing normals through the ABI.
    let sv = reg
        .instantiate(
            "KnnSurfaceVariation",
            &params(json!({"k": 8, "normals": true})),
        )
        .unwrap();
    let plane: Vec<Point3<f32>> = (0..100)
        .map(|i| Point3::new((i % 10) as f32, (i / 10) as f32, 5.0))
        .collect();
    let (out, _) = run(&*sv, PointCloud::from_points(plane)).unwrap();
    assert!(
        out.scalar("surface_variation")
            .unwrap()
            .iter()
            .all(|&s| s < 1e-6)
    );
    assert!(
        out.normals()
            .unwrap()
            .iter()
            .all(|n| n.z.abs() > 1.0 - 1e-5)
    );

    // Errors from the plugin keep their message.
    let e = reg
        .instantiate("KnnDensity", &params(json!({"k": 0})))
        .unwrap_err();
    assert!(
        matches!(&e, RegistryError::BadParams { stage, msg } if stage == "KnnDensity" && msg.contains("`k` must be at least 1")),
        "{e}"
    );
    let e = reg
        .instantiate("KnnDensity", &params(json!({"kk": 3})))
        .unwrap_err();
    assert!(
        e.to_string().contains("did you mean `k`"),
        "unknown parameters are refused by the spec: {e}"
    );
    let e = reg
        .instantiate("KnnDensity", &params(json!({"k": "many"})))
        .unwrap_err();
    assert!(e.to_string().contains("parameter `k` (usize)"), "{e}");
    let e = run(
        &*reg.instantiate("KnnDensity", &Map::new()).unwrap(),
        PointCloud::from_points(random_points(5, 1)),
    )
    .unwrap_err();
    assert!(e.contains("the cloud has 5 points; k = 8"), "{e}");

    // Loading the same file again (`--plugin` and `plugins: [...]` both naming it) is a no-op.
    let again = load_plugin(lib, &mut reg).unwrap();
    assert_eq!(again.stages, info.stages);
    assert!(
        again.notes.iter().any(|n| n.contains("already loaded")),
        "{:?}",
        again.notes
    );
    // A fresh registry can load it again (the library stays loaded and is shared).
    let mut other = Registry::builtin();
    load_plugin(lib, &mut other).unwrap();
    assert!(other.info("KnnSurfaceVariation").is_some());
}

#[test]
fn a_panic_in_a_loaded_plugin_is_an_error_not_an_abort() {
    let lib = &rust_plugins().1;
    let mut reg = Registry::builtin();
    load_plugin(lib, &mut reg).unwrap();
    let e = reg
        .instantiate("Panicker", &params(json!({"at": "create"})))
        .unwrap_err();
    assert_eq!(
        e.to_string(),
        "stage `Panicker`: the plugin panicked: panicking in create, as asked"
    );
    let stage = reg.instantiate("Panicker", &Map::new()).unwrap();
    for _ in 0..3 {
        let e = run(&*stage, PointCloud::from_points(random_points(4, 5))).unwrap_err();
        assert!(
            e.starts_with(
                "the plugin panicked: index out of bounds: the len is 4 but the index is 5"
            ),
            "{e}"
        );
    }
}

#[test]
fn a_c_plugin_works_through_the_header() {
    let lib = c_plugin("c_ok", &[]);
    let mut reg = Registry::builtin();
    let info = load_plugin(&lib, &mut reg).unwrap();
    assert_eq!(
        (info.name.as_str(), info.version.as_str()),
        ("c-test-plugin", "1.2.3")
    );
    assert!(
        info.compiler.starts_with("gcc") || info.compiler.starts_with("clang"),
        "{}",
        info.compiler
    );
    assert!(
        info.notes.iter().any(|n| n.contains("C ABI")),
        "{:?}",
        info.notes
    );
    assert_eq!(info.stages, ["CShift", "CScalarStats", "CFail", "CBadEmit"]);
    let dz = &reg.info("CShift").unwrap().params[0];
    assert_eq!((dz.unit.as_str(), &dz.default), ("mm", &json!(1.0)));

    // CShift emits new points (the input's attributes go), normals and a scalar.
    let pts = vec![Point3::new(1.0, 2.0, 3.0), Point3::new(-1.0, 0.5, 7.0)];
    let normals = vec![Vector3::new(0.0, 0.0, 1.0), Vector3::new(1.0, 0.0, 0.0)];
    let cloud = PointCloud::from_points(pts.clone())
        .with_normals(normals.clone())
        .unwrap()
        .with_scalar("dropped", vec![1.0, 2.0])
        .unwrap();
    let shift = reg
        .instantiate("CShift", &params(json!({"dz": 2.5})))
        .unwrap();
    let (out, _) = run(&*shift, cloud.clone()).unwrap();
    assert_eq!(
        out.points(),
        &[Point3::new(1.0, 2.0, 5.5), Point3::new(-1.0, 0.5, 9.5)]
    );
    assert_eq!(out.normals().unwrap(), &normals[..]);
    assert_eq!(out.scalar("z0").unwrap(), &[3.0, 7.0]);
    assert!(out.scalar("dropped").is_none());

    // CScalarStats reads every array of the view.
    let c = PointCloud::from_points(pts)
        .with_scalar("a", vec![1.0, 2.0])
        .unwrap()
        .with_scalar("b", vec![10.0, 20.0])
        .unwrap()
        .with_colors(vec![[1, 2, 3], [255, 0, 1]])
        .unwrap();
    let stats = reg.instantiate("CScalarStats", &Map::new()).unwrap();
    let (out, ctx) = run(&*stats, c).unwrap();
    assert_eq!(out.scalar("scalar_sum").unwrap(), &[11.0, 22.0]);
    assert_eq!(out.scalar("rgb_sum").unwrap(), &[6.0, 256.0]);
    assert_eq!(out.scalar("a").unwrap(), &[1.0, 2.0], "input scalars kept");
    assert_eq!(ctx.log().metrics.get("has_normals"), Some(0.0));
    assert_eq!(ctx.log().metrics.get("scalars"), Some(2.0));
    assert_eq!(ctx.log().metrics.values["scalars"].unit, "count");
    assert_eq!(
        ctx.log().warnings,
        ["hello from C: 2 points, first scalar a"]
    );
    let (_, ctx) = run(&*stats, cloud).unwrap();
    assert_eq!(ctx.log().metrics.get("has_normals"), Some(1.0));

    // Another file declaring the same stage names is refused, naming both files.
    let copy = tmp().join(format!("{DLL_PREFIX}c_ok_copy{DLL_SUFFIX}"));
    std::fs::copy(&lib, &copy).unwrap();
    let e = load_plugin(&copy, &mut reg).unwrap_err();
    let msg = e.to_string();
    assert!(
        matches!(
            &e,
            PluginError::Registry {
                source: RegistryError::Duplicate { stage, .. },
                ..
            } if stage == "CShift"
        ) && msg.contains("c_ok_copy")
            && msg.contains(&std::fs::canonicalize(&lib).unwrap().display().to_string()),
        "{msg}"
    );
}

#[test]
fn c_plugin_failures_become_errors_with_their_messages() {
    let lib = c_plugin("c_fail", &[]);
    let mut reg = Registry::builtin();
    load_plugin(&lib, &mut reg).unwrap();
    let e = reg
        .instantiate("CFail", &params(json!({"refuse": true})))
        .unwrap_err();
    assert_eq!(
        e.to_string(),
        "stage `CFail`: CFail: refused by C (refuse = true)"
    );
    let e = reg
        .instantiate("CShift", &params(json!({"dz": "up"})))
        .unwrap_err();
    assert!(e.to_string().contains("`dz` (f64) must be a number"), "{e}");

    let fail = reg.instantiate("CFail", &Map::new()).unwrap();
    let e = run(&*fail, PointCloud::from_points(random_points(3, 2))).unwrap_err();
    assert_eq!(e, "CFail always fails (3 points seen)");

    let bad = reg.instantiate("CBadEmit", &Map::new()).unwrap();
    let e = run(&*bad, PointCloud::from_points(random_points(3, 2))).unwrap_err();
    assert!(
        e.contains("emit(`cloud`): attribute `bad` has 1 values but the cloud has 3 points"),
        "{e}"
    );

    // An empty cloud never reaches the plugin.
    let e = run(&*fail, PointCloud::default()).unwrap_err();
    assert!(e.contains("empty"), "{e}");
}

#[test]
fn destroy_is_called_once_per_instance() {
    let lib = c_plugin("c_destroy", &[]);
    let mut reg = Registry::builtin();
    load_plugin(&lib, &mut reg).unwrap();
    // The plugin counts its live handles; read the counter through its own export.
    // SAFETY: the test library's `int c_test_live_handles(void)`.
    let probe = unsafe { libloading::Library::new(&lib) }.unwrap();
    let live = unsafe {
        *probe
            .get::<unsafe extern "C" fn() -> i32>(b"c_test_live_handles")
            .unwrap()
    };
    let count = || unsafe { live() };
    assert_eq!(count(), 0);
    let a = reg.instantiate("CShift", &Map::new()).unwrap();
    let b = reg.instantiate("CShift", &Map::new()).unwrap();
    assert_eq!(count(), 2);
    assert_eq!(a.params_json(), json!({"dz": 1.0}));
    drop(a);
    assert_eq!(count(), 1);
    drop(b);
    assert_eq!(count(), 0);
    // Refused parameters make no handle.
    assert!(
        reg.instantiate("CShift", &params(json!({"dz": null})))
            .is_err()
    );
    assert_eq!(count(), 0);
}

#[test]
fn a_stage_that_is_not_thread_safe_is_serialised() {
    let lib = c_plugin("c_threads", &[]);
    let mut reg = Registry::builtin();
    load_plugin(&lib, &mut reg).unwrap();
    let stage: Arc<dyn Stage> = Arc::from(reg.instantiate("CScalarStats", &Map::new()).unwrap());
    let cloud = PointCloud::from_points(random_points(50, 9));
    // The plugin fails a run that overlaps another on its handle; the host's mutex must
    // prevent that.
    std::thread::scope(|s| {
        let handles: Vec<_> = (0..4)
            .map(|_| {
                let (stage, cloud) = (stage.clone(), cloud.clone());
                s.spawn(move || {
                    for _ in 0..5 {
                        run(&*stage, cloud.clone()).unwrap();
                    }
                })
            })
            .collect();
        for h in handles {
            h.join().unwrap();
        }
    });
}

/// `lib` declares ABI version `found`: refused, naming the library and both versions, and
/// nothing of it (`stage`) registered.
fn assert_abi_refused(lib: &Path, found: u32, stage: &str) {
    let mut reg = Registry::builtin();
    let e = load_plugin(lib, &mut reg).unwrap_err();
    assert!(
        matches!(e, PluginError::AbiMismatch { expected, found: f, .. } if expected == SF_ABI_VERSION && f == found),
        "{e}"
    );
    let msg = e.to_string();
    assert!(msg.contains(&lib.display().to_string()), "{msg}");
    assert!(
        msg.contains(&format!("ABI version {found},")) && msg.contains("expects version 2"),
        "{msg}"
    );
    assert!(reg.info(stage).is_none(), "nothing registered");
}

#[test]
fn a_wrong_abi_version_is_refused_clearly() {
    assert_abi_refused(&c_plugin("c_abi99", &["SF_TEST_ABI=99"]), 99, "CShift");
}

#[test]
fn a_version_1_library_is_refused_by_name() {
    // A real version-1 plugin (its declarations frozen in the fixture), not a faked number.
    assert_abi_refused(&c_library("v1_plugin.c", "c_v1", &[]), 1, "OldX");
}

/// A regular `n`-gon of circumradius `r` in the plane z = 5, with a vector attribute `n1`
/// (the radial direction) and a scalar one `observed` (the vertex index).
fn polygon(n: usize, r: f64, closed: bool) -> Polyline {
    let ang = |i: usize| 2.0 * std::f64::consts::PI * i as f64 / n as f64;
    let mut p = Polyline::new(
        (0..n)
            .map(|i| Point3::new(r * ang(i).cos(), r * ang(i).sin(), 5.0))
            .collect(),
        closed,
    );
    p.attrs.set_vectors(
        "n1",
        (0..n)
            .map(|i| Vector3::new(ang(i).cos(), ang(i).sin(), 0.0))
            .collect(),
    );
    p.attrs
        .set_scalars("observed", (0..n).map(|i| i as f64).collect());
    p
}

#[test]
fn a_c_plugin_with_polyline_and_metrics_ports_works_through_the_header() {
    let lib = c_library("polyline.c", "c_polyline", &[]);
    let mut reg = Registry::builtin();
    let info = load_plugin(&lib, &mut reg).unwrap();
    assert_eq!(info.stages, ["CPolylineSmooth"]);
    let si = reg.info("CPolylineSmooth").unwrap();
    let ports = |p: &[seamflow_core::stage::PortSpec]| -> Vec<(String, PortType)> {
        p.iter().map(|p| (p.name.clone(), p.ty)).collect()
    };
    assert_eq!(
        ports(&si.inputs),
        [("points".to_string(), PortType::Polyline)]
    );
    assert_eq!(
        ports(&si.outputs),
        [
            ("points".to_string(), PortType::Polyline),
            ("stats".to_string(), PortType::Metrics)
        ]
    );

    // One pass of (1/4, 1/2, 1/4) on a closed regular n-gon moves every vertex radially to
    // r (1 + cos(2π/n)) / 2; the perimeter scales with it.
    let (n, r) = (12, 40.0);
    let stage = reg.instantiate("CPolylineSmooth", &Map::new()).unwrap();
    let input = polygon(n, r, true);
    let mut ctx = StageContext::new("smooth", None);
    let out = stage
        .run(
            &Inputs::new().with("points", Value::Polyline(Arc::new(input.clone()))),
            &mut ctx,
        )
        .unwrap();
    let Some(Value::Polyline(p)) = out.get("points") else {
        panic!("no polyline: {out:?}")
    };
    let want = r * (1.0 + (2.0 * std::f64::consts::PI / n as f64).cos()) / 2.0;
    assert!(p.closed && p.points.len() == n);
    for (a, b) in p.points.iter().zip(&input.points) {
        let rho = (a.x * a.x + a.y * a.y).sqrt();
        assert!((rho - want).abs() < 1e-12, "{rho} vs {want}");
        assert!((a.z - 5.0).abs() < 1e-12);
        // radially: the angle is kept
        assert!((a.y.atan2(a.x) - b.y.atan2(b.x)).abs() < 1e-12);
    }
    assert_eq!(p.attrs, input.attrs, "attributes forwarded unchanged");
    let Some(Value::Metrics(m)) = out.get("stats") else {
        panic!("no metrics: {out:?}")
    };
    let side = |r: f64| 2.0 * r * (std::f64::consts::PI / n as f64).sin();
    assert!((m.get("length_in").unwrap() - n as f64 * side(r)).abs() < 1e-9);
    assert!((m.get("length_out").unwrap() - n as f64 * side(want)).abs() < 1e-9);
    assert!((m.get("max_shift").unwrap() - (r - want)).abs() < 1e-9);
    assert_eq!(m.values["max_shift"].unit, "mm");

    // Open: the end points stay, a straight run stays straight.
    let line = Polyline::new(
        (0..6)
            .map(|i| Point3::new(i as f64 * 2.0, 1.0, -3.0))
            .collect(),
        false,
    );
    let three = reg
        .instantiate("CPolylineSmooth", &params(json!({"iterations": 3})))
        .unwrap();
    let out = three
        .run(
            &Inputs::new().with("points", Value::Polyline(Arc::new(line.clone()))),
            &mut StageContext::new("smooth", None),
        )
        .unwrap();
    let Some(Value::Polyline(p)) = out.get("points") else {
        panic!()
    };
    assert!(!p.closed);
    for (a, b) in p.points.iter().zip(&line.points) {
        assert!((a - b).norm() < 1e-12, "{a} vs {b}");
    }

    // The plugin's own refusal, and the host's: a cloud is not a polyline.
    let e = reg
        .instantiate("CPolylineSmooth", &params(json!({"iterations": 0})))
        .unwrap_err();
    assert!(
        e.to_string().contains("`iterations` must be in 1..=1000"),
        "{e}"
    );
    let e = stage
        .run(
            &Inputs::new().with(
                "points",
                Value::Cloud(Arc::new(PointCloud::from_points(random_points(3, 1)))),
            ),
            &mut StageContext::new("smooth", None),
        )
        .unwrap_err();
    assert!(
        e.to_string().contains("expected Polyline, got Cloud"),
        "{e}"
    );
}

#[test]
fn an_incompatible_core_version_is_refused() {
    let lib = c_plugin("c_core9", &["SF_TEST_CORE=\"9.0.0\""]);
    let e = load_plugin(&lib, &mut Registry::builtin()).unwrap_err();
    let msg = e.to_string();
    assert!(
        matches!(e, PluginError::CoreMismatch { .. })
            && msg.contains("seamflow-core 9.0.0")
            && msg.contains(CORE_VERSION),
        "{msg}"
    );
}

#[test]
fn broken_libraries_are_refused_clearly() {
    let mut reg = Registry::builtin();
    let nowhere = tmp().join("no-such-plugin.so");
    let e = load_plugin(&nowhere, &mut reg).unwrap_err();
    assert_eq!(
        e.to_string(),
        format!("plugin library `{}` does not exist", nowhere.display())
    );

    let text = tmp().join("not-a-library.so");
    std::fs::write(&text, "hello").unwrap();
    let e = load_plugin(&text, &mut reg).unwrap_err();
    assert!(
        matches!(e, PluginError::Open { .. })
            && e.to_string().starts_with("cannot load plugin library"),
        "{e}"
    );

    let lib = c_plugin("c_noentry", &["SF_TEST_NO_ENTRY"]);
    let e = load_plugin(&lib, &mut reg).unwrap_err();
    assert!(
        matches!(e, PluginError::NoEntry { .. })
            && e.to_string().contains(&format!(
                "is not a seamflow plugin: it does not export the symbol `{SF_ENTRY_SYMBOL}`"
            )),
        "{e}"
    );

    let lib = c_plugin("c_null", &["SF_TEST_NULL_DECL"]);
    let e = load_plugin(&lib, &mut reg).unwrap_err();
    assert!(
        matches!(e, PluginError::NullDecl { .. }) && e.to_string().contains("returned NULL"),
        "{e}"
    );

    let lib = c_plugin("c_badjson", &["SF_TEST_BAD_JSON"]);
    let e = load_plugin(&lib, &mut reg).unwrap_err();
    let msg = e.to_string();
    assert!(
        matches!(e, PluginError::BadDecl { .. })
            && msg.contains("stage `CFail`: params_json is not a JSON array"),
        "{msg}"
    );
    // All or nothing: the valid stages before it were not registered.
    assert!(reg.info("CShift").is_none());
}

#[test]
fn the_header_layout_matches_the_rust_definitions() {
    let exe = tmp().join("layout");
    let o = Command::new("cc")
        .args(["-std=c11", "-Wall", "-Werror", "-I"])
        .arg(root().join("core/include"))
        .arg(root().join("core/tests/c_plugin/layout.c"))
        .arg("-o")
        .arg(&exe)
        .output()
        .expect("these tests need a C compiler: `cc` (install gcc)");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let o = Command::new(&exe).output().unwrap();
    let c: BTreeMap<String, String> = String::from_utf8(o.stdout)
        .unwrap()
        .lines()
        .map(|l| {
            let (k, v) = l.split_once(' ').unwrap();
            (k.to_string(), v.to_string())
        })
        .collect();

    let mut rust: BTreeMap<String, String> = BTreeMap::new();
    macro_rules! size {
        ($t:ident) => {
            rust.insert(stringify!($t).into(), size_of::<$t>().to_string());
        };
    }
    macro_rules! off {
        ($t:ident, $($f:ident),+) => {
            $( rust.insert(
                format!("{}.{}", stringify!($t), stringify!($f)),
                std::mem::offset_of!($t, $f).to_string(),
            ); )+
        };
    }
    size!(SfPluginDecl);
    off!(
        SfPluginDecl,
        abi_version,
        core_version,
        compiler,
        name,
        version,
        stages,
        stage_count
    );
    size!(SfStageDecl);
    off!(
        SfStageDecl,
        name,
        doc,
        params_json,
        ports_json,
        flags,
        create,
        destroy,
        run
    );
    size!(SfColumn);
    off!(SfColumn, name, dtype, width, rows, data);
    size!(SfValue);
    off!(SfValue, type_name, meta_json, columns, column_count);
    size!(SfPortValues);
    off!(SfPortValues, port, values, count);
    size!(SfInputs);
    off!(SfInputs, ports, port_count);
    size!(SfOutput);
    off!(SfOutput, ctx, emit, warn, metric);
    size!(SfError);
    off!(SfError, ctx, set);
    rust.insert("SF_ABI_VERSION".into(), SF_ABI_VERSION.to_string());
    rust.insert("SF_OK".into(), SF_OK.to_string());
    rust.insert("SF_ERR".into(), SF_ERR.to_string());
    rust.insert(
        "SF_STAGE_THREAD_SAFE".into(),
        SF_STAGE_THREAD_SAFE.to_string(),
    );
    for (k, v) in [
        ("SF_DTYPE_F32", SF_DTYPE_F32),
        ("SF_DTYPE_F64", SF_DTYPE_F64),
        ("SF_DTYPE_U8", SF_DTYPE_U8),
        ("SF_DTYPE_U32", SF_DTYPE_U32),
    ] {
        rust.insert(k.into(), v.to_string());
    }
    rust.insert("SF_CORE_VERSION".into(), CORE_VERSION.into());
    rust.insert("SF_ENTRY_SYMBOL".into(), SF_ENTRY_SYMBOL.into());
    assert_eq!(c, rust);
}
