//! The HTML reports opened in a real browser: headless Chromium with software WebGL
//! (SwiftShader) loads the demo's report, an A/B report and a failed run's report from
//! `file://`, and the test reads back what the page found about itself (the `#sf-status`
//! element's `data-*` attributes: errors, WebGL, layers, scene objects, plots, external
//! URLs) and checks that a screenshot of the 3-D view is not blank.
//!
//! Without Chromium the test is skipped, except under CI (`CI=true`), where it fails:
//! `.ci/run` installs Debian's `chromium`.

mod common;

use common::{seamflow, synth_cases as cases, text};

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;

fn chromium() -> Option<PathBuf> {
    let path = std::env::var_os("PATH")?;
    for dir in std::env::split_paths(&path) {
        for name in ["chromium", "chromium-browser", "google-chrome"] {
            let p = dir.join(name);
            if p.is_file() {
                return Some(p);
            }
        }
    }
    if std::env::var("CI").is_ok_and(|v| v == "true") {
        panic!("chromium is not installed; CI must run the browser test (.ci/run installs it)");
    }
    None
}

/// Headless Chromium on `page` with `extra` arguments; its standard output.
fn browse(chrome: &Path, page: &Path, extra: &[&str]) -> String {
    let profile = tempfile::tempdir().unwrap();
    let url = format!("file://{}", std::fs::canonicalize(page).unwrap().display());
    let o = Command::new(chrome)
        .args([
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-quic",
            "--no-first-run",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            "--enable-unsafe-swiftshader",
            "--use-angle=swiftshader",
            "--hide-scrollbars",
            "--virtual-time-budget=15000",
            "--window-size=1280,1000",
        ])
        .arg(format!("--user-data-dir={}", profile.path().display()))
        .args(extra)
        .arg(&url)
        .output()
        .expect("run chromium");
    assert!(
        o.status.success(),
        "chromium failed on {url}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    String::from_utf8_lossy(&o.stdout).into_owned()
}

/// The `data-*` attributes of `#sf-status` in a dumped DOM.
fn status(dom: &str) -> BTreeMap<String, String> {
    let at = dom
        .find("id=\"sf-status\"")
        .expect("the page has #sf-status");
    let start = dom[..at].rfind('<').unwrap();
    let tag = &dom[start..start + dom[start..].find('>').unwrap()];
    let mut out = BTreeMap::new();
    let mut rest = tag;
    while let Some(i) = rest.find(" data-") {
        rest = &rest[i + 6..];
        let eq = rest.find("=\"").unwrap();
        let key = rest[..eq].to_string();
        rest = &rest[eq + 2..];
        let end = rest.find('"').unwrap();
        out.insert(key, rest[..end].replace("&amp;", "&"));
        rest = &rest[end + 1..];
    }
    out
}

/// Load `page`, check it is error-free and offline, and return its status.
fn open(chrome: &Path, page: &Path) -> BTreeMap<String, String> {
    let dom = browse(chrome, page, &["--dump-dom"]);
    let s = status(&dom);
    eprintln!("{}: {s:?}", page.display());
    assert_eq!(
        s.get("ready").map(String::as_str),
        Some("1"),
        "{}: {s:?}",
        page.display()
    );
    assert_eq!(
        s["errors"],
        "0",
        "{}: console errors: {}",
        page.display(),
        s["error-text"]
    );
    assert_eq!(
        s["external"],
        "0",
        "{}: a src/href points off the file",
        page.display()
    );
    // and in the file itself, no http(s) URL in any src or href
    let html = std::fs::read_to_string(page).unwrap();
    for attr in ["src=", "href="] {
        for q in ["\"", "'"] {
            for scheme in ["http:", "https:", "//"] {
                let bad = format!("{attr}{q}{scheme}");
                assert!(!html.contains(&bad), "{}: contains {bad}", page.display());
            }
        }
    }
    s
}

/// Grey-level variance of the screenshot inside `rect` (x, y, w, h in CSS px).
fn screenshot_variance(chrome: &Path, page: &Path, rect: [u32; 4]) -> f64 {
    let dir = tempfile::tempdir().unwrap();
    let png_path = dir.path().join("shot.png");
    browse(
        chrome,
        page,
        &[&format!("--screenshot={}", png_path.display())],
    );
    let decoder = png::Decoder::new(std::fs::File::open(&png_path).unwrap());
    let mut reader = decoder.read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size()];
    let info = reader.next_frame(&mut buf).unwrap();
    let ch = info.color_type.samples();
    let [x0, y0, w, h] = rect;
    let (mut n, mut sum, mut sum2) = (0f64, 0f64, 0f64);
    for y in y0..(y0 + h).min(info.height) {
        for x in x0..(x0 + w).min(info.width) {
            let i = (y as usize * info.width as usize + x as usize) * ch;
            let g = (buf[i] as f64 + buf[i + 1] as f64 + buf[i + 2] as f64) / 3.0;
            n += 1.0;
            sum += g;
            sum2 += g * g;
        }
    }
    assert!(
        n > 1000.0,
        "the 3-D view lies outside the screenshot: {rect:?}"
    );
    let mean = sum / n;
    let var = sum2 / n - mean * mean;
    eprintln!("{}: 3-D view grey-level variance {var:.1}", page.display());
    var
}

fn view_rect(s: &BTreeMap<String, String>) -> [u32; 4] {
    let v: Vec<u32> = s["view"].split(',').map(|x| x.parse().unwrap()).collect();
    [v[0], v[1], v[2], v[3]]
}

fn num(s: &BTreeMap<String, String>, k: &str) -> usize {
    s[k].parse().unwrap()
}

#[test]
fn the_demo_report_opens_offline_with_its_3d_view_and_plots() {
    let Some(chrome) = chromium() else {
        eprintln!("skipped: no chromium on PATH");
        return;
    };
    let d = tempfile::tempdir().unwrap();
    let o = seamflow(&["demo", "--out", "demo"], d.path());
    let (out, err) = text(&o);
    assert!(o.status.success(), "{out}\n{err}");
    let page = d.path().join("demo/run/report.html");
    assert!(
        out.contains(&format!(
            "report: {}",
            Path::new("demo/run/report.html").display()
        )),
        "{out}"
    );
    let bytes = std::fs::metadata(&page).unwrap().len();
    assert!(
        bytes < 8_000_000,
        "a 400k-point run's report is {bytes} bytes"
    );

    let s = open(&chrome, &page);
    assert_eq!(s["webgl"], "1", "{s:?}");
    // cloud, truth, prior, seam, key points, torch frames
    assert_eq!(num(&s, "layers"), 6, "{s:?}");
    assert_eq!(num(&s, "objects"), 6, "{s:?}");
    // Fig. 16 errors, histogram, stage times, torch jumps
    assert_eq!(num(&s, "plots"), 4, "{s:?}");
    assert!(num(&s, "points") > 200_000, "{s:?}"); // 200k cloud points plus the curves

    let var = screenshot_variance(&chrome, &page, view_rect(&s));
    assert!(
        var > 20.0,
        "the 3-D view looks blank: grey-level variance {var:.1}"
    );
}

/// The layers of issue 13's outputs: the seam's bridged points and `reach.json`'s unreachable
/// and colliding poses. The demo's seam is measured all round, so the test marks a stretch of
/// its `seam.csv` bridged (observed 0) as a sparse scan's refinement would; the robot is put
/// where the far side of the loop is out of reach, and the default torch checked against the
/// demo's scan.
#[test]
fn a_run_report_shows_bridged_points_and_the_robots_problem_poses() {
    let Some(chrome) = chromium() else {
        eprintln!("skipped: no chromium on PATH");
        return;
    };
    let d = tempfile::tempdir().unwrap();
    let o = seamflow(&["demo", "--out", "demo", "--no-report"], d.path());
    let (out, err) = text(&o);
    assert!(o.status.success(), "{out}\n{err}");
    let run = d.path().join("demo/run");
    let seam = std::fs::read_to_string(run.join("seam.csv")).unwrap();
    assert!(seam.starts_with("x,y,z,observed\n"), "{}", &seam[..40]);
    let marked: String = seam
        .lines()
        .enumerate()
        .map(|(i, l)| {
            if (100..150).contains(&i) {
                format!("{},0\n", l.rsplit_once(',').unwrap().0)
            } else {
                format!("{l}\n")
            }
        })
        .collect();
    std::fs::write(run.join("seam.csv"), marked).unwrap();
    // the robot 600 mm behind the loop's centre
    let traj = std::fs::read_to_string(run.join("trajectory.csv")).unwrap();
    let rows: Vec<Vec<f64>> = traj
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect();
    let c: Vec<f64> = (0..3)
        .map(|k| rows.iter().map(|r| r[k]).sum::<f64>() / rows.len() as f64)
        .collect();
    let base = format!("{},{},{}", c[0] - 600.0, c[1], c[2] - 50.0);
    let o = seamflow(
        &[
            "reach",
            "--trajectory",
            "demo/run/trajectory.json",
            "--robot",
            "ur5e",
            "--base",
            &base,
            "--tool",
            "0,0,200",
            "--cloud",
            "demo/case/scan.ply",
            "--out",
            "demo/run",
        ],
        d.path(),
    );
    let (out, err) = text(&o);
    assert_eq!(
        o.status.code(),
        Some(1),
        "part of the loop is out of reach\n{out}\n{err}"
    );
    assert!(out.contains("blocked (OutOfReach)"), "{out}");
    let o = seamflow(&["report", "demo/run"], d.path());
    let (out, err) = text(&o);
    assert!(o.status.success(), "{out}\n{err}");
    let page = run.join("report.html");
    let html = std::fs::read_to_string(&page).unwrap();
    assert!(html.contains("seam bridged on the model (not measured): 50 points"));
    let s = open(&chrome, &page);
    assert_eq!(s["webgl"], "1", "{s:?}");
    // the demo's six, plus bridged seam points, unreachable poses, colliding poses
    assert_eq!(num(&s, "layers"), 9, "{s:?}");
    assert_eq!(num(&s, "objects"), 9, "{s:?}");
    // and the joints and the torch clearance along the path
    assert_eq!(num(&s, "plots"), 6, "{s:?}");
    let var = screenshot_variance(&chrome, &page, view_rect(&s));
    assert!(
        var > 20.0,
        "the 3-D view looks blank: grey-level variance {var:.1}"
    );
}

#[test]
fn an_ab_report_and_its_run_reports_open_offline() {
    let Some(chrome) = chromium() else {
        eprintln!("skipped: no chromium on PATH");
        return;
    };
    let d = tempfile::tempdir().unwrap();
    let cs = cases(d.path(), 2);
    let saddle = Path::new(env!("CARGO_MANIFEST_DIR")).join("../graphs/saddle.ron");
    let b = d.path().join("saddle_coarse.ron");
    std::fs::write(
        &b,
        format!(
            "Variant(base: {:?}, name: \"saddle_coarse\", set: {{\"dense.step\": 0.5}})",
            saddle.display().to_string()
        ),
    )
    .unwrap();
    let o = seamflow(
        &[
            "ab",
            saddle.to_str().unwrap(),
            b.to_str().unwrap(),
            "--cases",
            cs.to_str().unwrap(),
            "--out",
            "ab",
            "--report",
            "--svg",
            "figs",
        ],
        d.path(),
    );
    let (out, err) = text(&o);
    assert!(o.status.success(), "{out}\n{err}");
    assert!(out.contains("report: ab/ab.html"), "{out}");
    let page = d.path().join("ab/ab.html");
    let s = open(&chrome, &page);
    assert_eq!(s["webgl"], "none", "the A/B page has no 3-D view");
    // ME and RMSE bars per case, two A-vs-B scatters
    assert_eq!(num(&s, "plots"), 4, "{s:?}");
    assert_eq!(
        num(&s, "links"),
        4,
        "a link to each of the 2 × 2 run reports: {s:?}"
    );
    for f in [
        "cases_me",
        "cases_rmse",
        "ab_scatter_rmse_3d",
        "ab_scatter_me",
    ] {
        let svg = std::fs::read_to_string(d.path().join("figs").join(format!("{f}.svg"))).unwrap();
        assert!(svg.starts_with("<svg xmlns="), "{f}");
    }
    // a run report linked from the page: cloud, truth, seam, its points bridged on the model
    // (this sparse 40k-point case refines about three quarters of its stations; the rest of
    // its 387 seam points are the model's), key points, torch frames
    let run = d.path().join("ab/runs/case1/B/report.html");
    let html = std::fs::read_to_string(&run).unwrap();
    let tag = "seam bridged on the model (not measured): ";
    let bridged: usize = html
        .split(tag)
        .nth(1)
        .and_then(|t| t.split(' ').next())
        .and_then(|n| n.parse().ok())
        .expect("the bridged layer");
    assert!(
        (1..387).contains(&bridged),
        "{bridged} of 387 points bridged"
    );
    let s = open(&chrome, &run);
    assert_eq!(s["webgl"], "1");
    assert_eq!(num(&s, "layers"), 6, "{s:?}");
    let var = screenshot_variance(&chrome, &run, view_rect(&s));
    assert!(
        var > 20.0,
        "the 3-D view looks blank: grey-level variance {var:.1}"
    );
}

#[test]
fn a_failed_runs_report_names_the_node_and_shows_its_cloud() {
    let Some(chrome) = chromium() else {
        eprintln!("skipped: no chromium on PATH");
        return;
    };
    let d = tempfile::tempdir().unwrap();
    // a lone pipe: no second cylinder, so no seam
    let mut xyz = String::from("x y z\n");
    for i in 0..200 {
        for j in 0..60 {
            let a = j as f64 / 60.0 * std::f64::consts::TAU;
            let _ = std::fmt::Write::write_fmt(
                &mut xyz,
                format_args!("{} {} {}\n", i as f64 * 1.0, 50.0 * a.cos(), 50.0 * a.sin()),
            );
        }
    }
    std::fs::write(d.path().join("pipe.xyz"), xyz).unwrap();
    let graph = Path::new(env!("CARGO_MANIFEST_DIR")).join("../graphs/saddle.ron");
    let o = seamflow(
        &[
            "run",
            graph.to_str().unwrap(),
            "--input",
            "pipe.xyz",
            "--out",
            "fail",
            "--report",
        ],
        d.path(),
    );
    let (out, err) = text(&o);
    assert_eq!(o.status.code(), Some(1), "{out}\n{err}");
    let page = d.path().join("fail/report.html");
    let html = std::fs::read_to_string(&page).unwrap();
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.path().join("fail/report.json")).unwrap())
            .unwrap();
    let node = report["failed_node"]
        .as_str()
        .expect("report.json names the failed node");
    assert!(
        html.contains(&format!("The run failed at node <code>{node}</code>")),
        "{node}"
    );
    assert!(html.contains(&svg_esc(report["error"].as_str().unwrap())));
    let s = open(&chrome, &page);
    assert_eq!(s["webgl"], "1");
    assert!(
        num(&s, "layers") >= 1 && num(&s, "points") > 0,
        "the cloud up to the failure: {s:?}"
    );
}

fn svg_esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
        .replace('\'', "&#39;")
}
