//! `trajectory.json` as `WriteTrajectory` (seamflow-plugins, `torch/writers.rs`) writes it:
//! `{"format": "seamflow-trajectory", "version": 1, "closed", "repeats_first", "count",
//! "poses": [{"position": [x, y, z] mm, "quaternion_wxyz": [w, x, y, z], "rotation": 3×3,
//! "observed": true|false, "segment": 0, 1, ...}]}`, each pose mapping the torch frame into
//! the scan frame; `observed` (measured, or bridged on the fitted model) becomes the `observed`
//! attribute, `segment` (the stretch welded as one pass, when only the observed ones were
//! kept) the `segment` attribute.

use std::path::Path;

use nalgebra::{Isometry3, Matrix3, Quaternion, Translation3, UnitQuaternion};
use seamflow_core::value::Trajectory;
use seamflow_core::value::attributes::{OBSERVED, SEGMENT};
use serde_json::Value;

use super::ExportError;

/// Read `path`. A repeated closing pose (`repeats_first`) is dropped, so the result is the
/// trajectory the writer was given; the exporters close the loop again.
pub fn read_trajectory_json(path: &Path) -> Result<Trajectory, ExportError> {
    let text = std::fs::read_to_string(path).map_err(|e| ExportError::File {
        path: path.to_path_buf(),
        msg: e.to_string(),
    })?;
    parse_trajectory_json(&text, path)
}

/// Parse `trajectory.json` text; `path` only names the source in errors.
pub fn parse_trajectory_json(text: &str, path: &Path) -> Result<Trajectory, ExportError> {
    let err = |field: &str, msg: String| ExportError::Parse {
        path: path.to_path_buf(),
        field: field.to_string(),
        msg,
    };
    let v: Value = serde_json::from_str(text).map_err(|e| {
        err(
            "(file)",
            format!("not JSON (line {}, column {}): {e}", e.line(), e.column()),
        )
    })?;
    if v.get("format").and_then(Value::as_str) != Some("seamflow-trajectory") {
        return Err(err(
            "format",
            "expected \"seamflow-trajectory\" (a file written by WriteTrajectory)".into(),
        ));
    }
    match v.get("version").and_then(Value::as_u64) {
        Some(1) => {}
        other => {
            return Err(err(
                "version",
                format!(
                    "expected 1, found {}",
                    other.map_or("none".into(), |n| n.to_string())
                ),
            ));
        }
    }
    let flag = |name: &str| -> Result<bool, ExportError> {
        match v.get(name) {
            None => Ok(false),
            Some(b) => b
                .as_bool()
                .ok_or_else(|| err(name, format!("expected true or false, found {b}"))),
        }
    };
    let closed = flag("closed")?;
    let repeats_first = flag("repeats_first")?;
    let poses = v
        .get("poses")
        .and_then(Value::as_array)
        .ok_or_else(|| err("poses", "expected an array of poses".into()))?;
    if let Some(c) = v.get("count")
        && c.as_u64() != Some(poses.len() as u64)
    {
        return Err(err(
            "count",
            format!("{c}, but the file holds {} poses", poses.len()),
        ));
    }
    let numbers = |p: &Value, i: usize, key: &str, n: usize| -> Result<Vec<f64>, ExportError> {
        let field = format!("poses[{i}].{key}");
        let a = p
            .get(key)
            .and_then(Value::as_array)
            .filter(|a| a.len() == n)
            .ok_or_else(|| err(&field, format!("expected an array of {n} numbers")))?;
        a.iter()
            .map(|x| x.as_f64().filter(|f| f.is_finite()))
            .collect::<Option<Vec<f64>>>()
            .ok_or_else(|| err(&field, "expected finite numbers".into()))
    };
    let mut out = Vec::with_capacity(poses.len());
    // per-pose `observed` (true / false, or 1 / 0): all poses or none
    let mut observed: Vec<f64> = Vec::new();
    // per-pose `segment` (0, 1, ..., never decreasing): all poses or none
    let mut segment: Vec<f64> = Vec::new();
    for (i, p) in poses.iter().enumerate() {
        let field = format!("poses[{i}].observed");
        match p.get("observed") {
            None if observed.is_empty() => {}
            None => {
                return Err(err(
                    &field,
                    "missing, but earlier poses carry the flag (all poses or none)".into(),
                ));
            }
            Some(o) => {
                if observed.len() != i {
                    return Err(err(
                        &field,
                        "present, but pose 0 has no flag (all poses or none)".into(),
                    ));
                }
                let f = match o {
                    Value::Bool(b) => f64::from(u8::from(*b)),
                    Value::Number(n) if n.as_f64() == Some(0.0) || n.as_f64() == Some(1.0) => {
                        n.as_f64().unwrap_or(0.0)
                    }
                    other => {
                        return Err(err(
                            &field,
                            format!("expected true / false (or 1 / 0), found {other}"),
                        ));
                    }
                };
                observed.push(f);
            }
        }
        let field = format!("poses[{i}].segment");
        match p.get(SEGMENT) {
            None if segment.is_empty() => {}
            None => {
                return Err(err(
                    &field,
                    "missing, but earlier poses carry it (all poses or none)".into(),
                ));
            }
            Some(g) => {
                if segment.len() != i {
                    return Err(err(
                        &field,
                        "present, but pose 0 has none (all poses or none)".into(),
                    ));
                }
                let g = g
                    .as_u64()
                    .filter(|&g| g <= u64::from(u32::MAX))
                    .ok_or_else(|| {
                        err(&field, format!("expected a whole number >= 0, found {g}"))
                    })? as f64;
                if let Some(&last) = segment.last()
                    && g < last
                {
                    return Err(err(
                        &field,
                        format!(
                            "{g} after {last}: segments must not decrease along the trajectory"
                        ),
                    ));
                }
                segment.push(g);
            }
        }
        let x = numbers(p, i, "position", 3)?;
        let q = numbers(p, i, "quaternion_wxyz", 4)?;
        let q = Quaternion::new(q[0], q[1], q[2], q[3]);
        if (q.norm() - 1.0).abs() > 1e-6 {
            return Err(err(
                &format!("poses[{i}].quaternion_wxyz"),
                format!("norm {} (expected a unit quaternion)", q.norm()),
            ));
        }
        let q = UnitQuaternion::from_quaternion(q);
        // the matrix is redundant: when present it must agree
        if let Some(rows) = p.get("rotation") {
            let field = format!("poses[{i}].rotation");
            let r: Option<Vec<Vec<f64>>> = rows.as_array().filter(|a| a.len() == 3).and_then(|a| {
                a.iter()
                    .map(|row| {
                        row.as_array()
                            .filter(|r| r.len() == 3)
                            .and_then(|r| r.iter().map(Value::as_f64).collect())
                    })
                    .collect()
            });
            let r = r.ok_or_else(|| err(&field, "expected 3 rows of 3 numbers".into()))?;
            let m = Matrix3::from_fn(|a, b| r[a][b]);
            let d = (m - q.to_rotation_matrix().into_inner()).abs().max();
            if d > 1e-6 {
                return Err(err(
                    &field,
                    format!("differs from quaternion_wxyz by {d:.2e}"),
                ));
            }
        }
        out.push(Isometry3::from_parts(
            Translation3::new(x[0], x[1], x[2]),
            q,
        ));
    }
    if out.is_empty() {
        return Err(err("poses", "no poses".into()));
    }
    if repeats_first && out.len() > 1 {
        let (a, b) = (out[0], out[out.len() - 1]);
        if (a.translation.vector - b.translation.vector).norm() > 1e-9
            || a.rotation.angle_to(&b.rotation) > 1e-9
        {
            return Err(err(
                "repeats_first",
                "true, but the last pose is not the first".into(),
            ));
        }
        out.pop();
        observed.truncate(out.len());
        segment.truncate(out.len());
    }
    let mut t = Trajectory::new(out, closed);
    if !observed.is_empty() {
        t.attrs.set_scalars(OBSERVED, observed);
    }
    if !segment.is_empty() {
        t.attrs.set_scalars(SEGMENT, segment);
    }
    Ok(t)
}

#[cfg(test)]
mod tests {
    use super::*;

    const GOOD: &str = r#"{"format": "seamflow-trajectory", "version": 1, "closed": true,
        "repeats_first": true, "count": 3, "poses": [
        {"index": 0, "position": [1, 2, 3], "quaternion_wxyz": [0, 1, 0, 0],
         "rotation": [[1, 0, 0], [0, -1, 0], [0, 0, -1]]},
        {"index": 1, "position": [2, 2, 3], "quaternion_wxyz": [0, -1, 0, 0]},
        {"index": 2, "position": [1, 2, 3], "quaternion_wxyz": [0, 1, 0, 0]}]}"#;

    fn e(text: &str) -> String {
        parse_trajectory_json(text, Path::new("t.json"))
            .unwrap_err()
            .to_string()
    }

    #[test]
    fn reads_what_the_writer_writes_and_names_bad_fields() {
        let t = parse_trajectory_json(GOOD, Path::new("t.json")).unwrap();
        assert!(t.closed);
        assert_eq!(t.poses.len(), 2, "the repeated closing pose is dropped");
        assert_eq!(t.poses[1].translation.vector.x, 2.0);
        assert!(e("[").starts_with("t.json: (file): not JSON"));
        assert!(e(&GOOD.replace("seamflow-trajectory", "x")).contains("t.json: format:"));
        assert!(
            e(&GOOD.replace("\"version\": 1", "\"version\": 2"))
                .contains("version: expected 1, found 2")
        );
        assert!(
            e(&GOOD.replace("[2, 2, 3]", "[2, 2]"))
                .contains("poses[1].position: expected an array of 3")
        );
        assert!(
            e(&GOOD.replace("[0, -1, 0, 0]", "[0, -2, 0, 0]"))
                .contains("poses[1].quaternion_wxyz: norm 2")
        );
        assert!(
            e(&GOOD.replace("[0, 0, -1]]", "[0, 0, 1]]")).contains("poses[0].rotation: differs")
        );
        assert!(
            e(&GOOD.replace("\"count\": 3", "\"count\": 4"))
                .contains("count: 4, but the file holds 3")
        );
        assert!(
            e(&GOOD.replace(
                "\"position\": [1, 2, 3], \"quaternion_wxyz\": [0, 1, 0, 0]}]",
                "\"position\": [9, 2, 3], \"quaternion_wxyz\": [0, 1, 0, 0]}]"
            ))
            .contains("repeats_first: true, but")
        );
        assert!(
            e(&GOOD.replace("\"closed\": true", "\"closed\": 1"))
                .contains("closed: expected true or false")
        );
        assert!(t.attrs.scalars(OBSERVED).is_none());
        // observed flags: read, and all or none
        let flagged = GOOD
            .replace("\"index\": 0,", "\"index\": 0, \"observed\": true,")
            .replace(
                "\"position\": [2, 2, 3],",
                "\"position\": [2, 2, 3], \"observed\": false,",
            )
            .replace("\"index\": 2,", "\"index\": 2, \"observed\": 1,");
        let t = parse_trajectory_json(&flagged, Path::new("t.json")).unwrap();
        assert_eq!(t.attrs.scalars(OBSERVED), Some(&[1.0, 0.0][..]));
        assert!(
            e(&flagged.replace("\"observed\": false,", "")).contains("poses[1].observed: missing")
        );
        assert!(
            e(&flagged.replace("\"observed\": false,", "\"observed\": \"no\","))
                .contains("poses[1].observed: expected true / false")
        );
    }

    #[test]
    fn segments_are_read_all_or_none_whole_and_non_decreasing() {
        let open = GOOD
            .replace("\"closed\": true", "\"closed\": false")
            .replace("\"repeats_first\": true", "\"repeats_first\": false");
        let seg = |a: &str, b: &str, c: &str| {
            open.replace("\"index\": 0,", &format!("\"index\": 0, {a}"))
                .replace(
                    "\"position\": [2, 2, 3],",
                    &format!("\"position\": [2, 2, 3], {b}"),
                )
                .replace("\"index\": 2,", &format!("\"index\": 2, {c}"))
        };
        let t = parse_trajectory_json(
            &seg("\"segment\": 0,", "\"segment\": 1,", "\"segment\": 1,"),
            Path::new("t.json"),
        )
        .unwrap();
        assert_eq!(t.attrs.scalars(SEGMENT), Some(&[0.0, 1.0, 1.0][..]));
        assert!(
            parse_trajectory_json(&open, Path::new("t.json"))
                .unwrap()
                .attrs
                .scalars(SEGMENT)
                .is_none()
        );
        let m = e(&seg("\"segment\": 0,", "", "\"segment\": 1,"));
        assert!(m.contains("poses[1].segment: missing"), "{m}");
        let m = e(&seg("", "\"segment\": 0,", "\"segment\": 1,"));
        assert!(m.contains("poses[1].segment: present, but pose 0"), "{m}");
        let m = e(&seg(
            "\"segment\": 1,",
            "\"segment\": 0,",
            "\"segment\": 1,",
        ));
        assert!(m.contains("poses[1].segment: 0 after 1"), "{m}");
        for bad in ["-1", "0.5", "\"a\""] {
            let m = e(&seg(
                "\"segment\": 0,",
                &format!("\"segment\": {bad},"),
                "\"segment\": 1,",
            ));
            assert!(
                m.contains("poses[1].segment: expected a whole number"),
                "{m}"
            );
        }
    }
}
