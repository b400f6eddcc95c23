//! The host's callbacks: where a plugin's results, warnings, metrics and error messages land.
//! Each copies what it is given and checks the stage contract (see [`super::abi`]) as it goes.

use std::ffi::{CStr, c_char, c_void};

use nalgebra::{Point3, Vector3};

use super::abi::{SF_ERR, SF_OK, SfError, SfOutput};

/// Receives the first error message set through an [`SfError`].
#[derive(Default)]
pub(super) struct MessageSlot {
    pub(super) msg: Option<String>,
}

impl MessageSlot {
    /// The C view of this slot; valid while `self` is neither moved nor otherwise used.
    pub(super) fn sf_error(&mut self) -> SfError {
        SfError {
            ctx: (self as *mut Self).cast(),
            set: host_set_error,
        }
    }
}

unsafe extern "C" fn host_set_error(ctx: *mut c_void, msg: *const c_char) {
    // SAFETY: `ctx` is the MessageSlot of this call (see `sf_error`); `msg` a C string.
    let slot = unsafe { &mut *ctx.cast::<MessageSlot>() };
    if slot.msg.is_none() {
        slot.msg = Some(unsafe { lossy(msg) }.unwrap_or_else(|| "(NULL error message)".into()));
    }
}

/// Collects what a plugin's `run` emits, checking the contract as it goes.
pub(super) struct RunSink {
    /// Points in the output cloud: the input's, or as many as were emitted.
    pub(super) len: usize,
    pub(super) points: Option<Vec<Point3<f32>>>,
    pub(super) normals: Option<Vec<Vector3<f32>>>,
    pub(super) scalars: Vec<(String, Vec<f32>)>,
    pub(super) warnings: Vec<String>,
    pub(super) metrics: Vec<(String, f64, String)>,
    /// The first contract violation; fails the run.
    pub(super) refused: Option<String>,
}

impl RunSink {
    pub(super) fn new(len: usize) -> Self {
        Self {
            len,
            points: None,
            normals: None,
            scalars: Vec::new(),
            warnings: Vec::new(),
            metrics: Vec::new(),
            refused: None,
        }
    }

    /// The C view of this sink; valid while `self` is neither moved nor otherwise used.
    pub(super) fn sf_output(&mut self) -> SfOutput {
        SfOutput {
            ctx: (self as *mut Self).cast(),
            emit_points: host_emit_points,
            emit_normals: host_emit_normals,
            emit_scalar: host_emit_scalar,
            warn: host_warn,
            metric: host_metric,
        }
    }

    fn refuse(&mut self, why: String) -> i32 {
        if self.refused.is_none() {
            self.refused = Some(why);
        }
        SF_ERR
    }

    fn check_len(&mut self, what: &str, n: usize) -> Result<(), i32> {
        if n != self.len {
            let whose = if self.points.is_some() {
                "emitted"
            } else {
                "input"
            };
            return Err(self.refuse(format!(
                "{what}: {n} values, but the output cloud has {} points (the {whose} points)",
                self.len
            )));
        }
        Ok(())
    }
}

/// Copy `n` float triples from a plugin.
///
/// # Safety
/// `p` is NULL or points to `3 * n` readable, aligned floats.
unsafe fn triples<'a>(p: *const f32, n: usize, what: &str) -> Result<&'a [[f32; 3]], String> {
    if n == 0 {
        return Ok(&[]);
    }
    if p.is_null() {
        return Err(format!("{what}: NULL pointer for {n} values"));
    }
    if n.checked_mul(12).is_none_or(|b| b > isize::MAX as usize) {
        return Err(format!("{what}: {n} points is impossibly many"));
    }
    // SAFETY: by the caller; the slice is used only during the callback.
    Ok(unsafe { std::slice::from_raw_parts(p.cast::<[f32; 3]>(), n) })
}

/// # Safety
/// `ctx` is the [`RunSink`] of the current run.
unsafe fn sink<'a>(ctx: *mut c_void) -> &'a mut RunSink {
    // SAFETY: by the caller.
    unsafe { &mut *ctx.cast::<RunSink>() }
}

unsafe extern "C" fn host_emit_points(ctx: *mut c_void, xyz: *const f32, n: usize) -> i32 {
    // SAFETY: the host passed its sink as ctx; the plugin promises 3n floats at xyz.
    let s = unsafe { sink(ctx) };
    if s.refused.is_some() {
        return SF_ERR;
    }
    if s.points.is_some() {
        return s.refuse("emit_points was called twice".into());
    }
    if s.normals.is_some() || !s.scalars.is_empty() {
        return s.refuse("emit_points must come before emit_normals and emit_scalar".into());
    }
    let t = match unsafe { triples(xyz, n, "emit_points") } {
        Ok(t) => t,
        Err(e) => return s.refuse(e),
    };
    if let Some(i) = t.iter().position(|p| !p.iter().all(|c| c.is_finite())) {
        let [x, y, z] = t[i];
        return s.refuse(format!(
            "emit_points: point {i} is not finite ({x}, {y}, {z})"
        ));
    }
    s.points = Some(t.iter().map(|&[x, y, z]| Point3::new(x, y, z)).collect());
    s.len = n;
    SF_OK
}

unsafe extern "C" fn host_emit_normals(ctx: *mut c_void, xyz: *const f32, n: usize) -> i32 {
    // SAFETY: as in host_emit_points.
    let s = unsafe { sink(ctx) };
    if s.refused.is_some() {
        return SF_ERR;
    }
    if s.normals.is_some() {
        return s.refuse("emit_normals was called twice".into());
    }
    if let Err(code) = s.check_len("emit_normals", n) {
        return code;
    }
    match unsafe { triples(xyz, n, "emit_normals") } {
        Ok(t) => {
            s.normals = Some(t.iter().map(|&[x, y, z]| Vector3::new(x, y, z)).collect());
            SF_OK
        }
        Err(e) => s.refuse(e),
    }
}

unsafe extern "C" fn host_emit_scalar(
    ctx: *mut c_void,
    name: *const c_char,
    values: *const f32,
    n: usize,
) -> i32 {
    // SAFETY: as in host_emit_points; `name` a C string, `values` n floats.
    let s = unsafe { sink(ctx) };
    if s.refused.is_some() {
        return SF_ERR;
    }
    let Some(name) = (unsafe { lossy(name) }).filter(|n| !n.is_empty()) else {
        return s.refuse("emit_scalar: the name is NULL or empty".into());
    };
    let what = format!("emit_scalar(`{name}`)");
    if s.scalars.iter().any(|(n, _)| *n == name) {
        return s.refuse(format!("{what} was called twice"));
    }
    if let Err(code) = s.check_len(&what, n) {
        return code;
    }
    if n > 0 && values.is_null() {
        return s.refuse(format!("{what}: NULL pointer for {n} values"));
    }
    let v = if n == 0 {
        Vec::new()
    } else {
        // SAFETY: non-NULL, n floats (n equals a real cloud's length, so it is not absurd).
        unsafe { std::slice::from_raw_parts(values, n) }.to_vec()
    };
    s.scalars.push((name, v));
    SF_OK
}

unsafe extern "C" fn host_warn(ctx: *mut c_void, msg: *const c_char) {
    // SAFETY: as in host_emit_points.
    let s = unsafe { sink(ctx) };
    s.warnings
        .push(unsafe { lossy(msg) }.unwrap_or_else(|| "(NULL warning)".into()));
}

unsafe extern "C" fn host_metric(
    ctx: *mut c_void,
    name: *const c_char,
    value: f64,
    unit: *const c_char,
) {
    // SAFETY: as in host_emit_points.
    let s = unsafe { sink(ctx) };
    let Some(name) = (unsafe { lossy(name) }).filter(|n| !n.is_empty()) else {
        s.warnings
            .push("the plugin sent a metric without a name (ignored)".into());
        return;
    };
    let unit = unsafe { lossy(unit) }.unwrap_or_default();
    s.metrics.push((name, value, unit));
}

/// A string from a callback, copied; invalid UTF-8 is replaced rather than refused (it is only
/// a message).
///
/// # Safety
/// `p` is NULL or a NUL-terminated string.
unsafe fn lossy(p: *const c_char) -> Option<String> {
    if p.is_null() {
        return None;
    }
    // SAFETY: by the caller.
    Some(unsafe { CStr::from_ptr(p) }.to_string_lossy().into_owned())
}
