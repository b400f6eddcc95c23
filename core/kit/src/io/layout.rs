//! What every reader shares: numeric types, what a named property becomes (its [`Role`]),
//! and the [`Sink`] that collects decoded records into cloud arrays.
//!
//! Readers decode straight into `f32` (positions through `f64` so a scale such as m→mm is
//! applied before the single rounding), one record at a time, with no per-point allocation.

use std::collections::HashSet;
use std::sync::Arc;

use nalgebra::{Point3, Vector3};

use super::Fault;
use crate::cloud::{CloudError, PointCloud};

/// A numeric type of a binary property or field.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Num {
    I8,
    U8,
    I16,
    U16,
    I32,
    U32,
    I64,
    U64,
    F32,
    F64,
}

impl Num {
    pub fn size(self) -> usize {
        match self {
            Num::I8 | Num::U8 => 1,
            Num::I16 | Num::U16 => 2,
            Num::I32 | Num::U32 | Num::F32 => 4,
            Num::I64 | Num::U64 | Num::F64 => 8,
        }
    }

    pub fn is_float(self) -> bool {
        matches!(self, Num::F32 | Num::F64)
    }

    /// The value at `data[pos..]`, or `None` past the end. `big` selects big-endian.
    #[inline]
    pub fn read(self, data: &[u8], pos: usize, big: bool) -> Option<f64> {
        macro_rules! rd {
            ($t:ty, $n:literal) => {{
                let b: [u8; $n] = data.get(pos..pos.checked_add($n)?)?.try_into().ok()?;
                (if big {
                    <$t>::from_be_bytes(b)
                } else {
                    <$t>::from_le_bytes(b)
                }) as f64
            }};
        }
        Some(match self {
            Num::I8 => *data.get(pos)? as i8 as f64,
            Num::U8 => *data.get(pos)? as f64,
            Num::I16 => rd!(i16, 2),
            Num::U16 => rd!(u16, 2),
            Num::I32 => rd!(i32, 4),
            Num::U32 => rd!(u32, 4),
            Num::I64 => rd!(i64, 8),
            Num::U64 => rd!(u64, 8),
            Num::F32 => rd!(f32, 4),
            Num::F64 => rd!(f64, 8),
        })
    }

    /// The raw 32 bits at `data[pos..]` (packed `rgb`), or `None` past the end.
    #[inline]
    pub fn read_bits32(data: &[u8], pos: usize, big: bool) -> Option<u32> {
        let b: [u8; 4] = data.get(pos..pos.checked_add(4)?)?.try_into().ok()?;
        Some(if big {
            u32::from_be_bytes(b)
        } else {
            u32::from_le_bytes(b)
        })
    }
}

/// A fixed-size number decoded from bytes, for the column loops of [`Sink::column`].
trait Raw: Copy {
    const N: usize;
    fn get(b: &[u8], big: bool) -> Self;
    fn f(self) -> f64;
}

macro_rules! raw {
    ($($t:ty),*) => {$(
        impl Raw for $t {
            const N: usize = std::mem::size_of::<$t>();
            #[inline(always)]
            fn get(b: &[u8], big: bool) -> Self {
                let Ok(a) = <[u8; std::mem::size_of::<$t>()]>::try_from(b) else {
                    return 0 as $t;
                };
                if big { <$t>::from_be_bytes(a) } else { <$t>::from_le_bytes(a) }
            }
            #[inline(always)]
            fn f(self) -> f64 {
                self as f64
            }
        }
    )*};
}
raw!(i8, u8, i16, u16, i32, u32, i64, u64, f32, f64);

/// Call `f(i, value)` for the values at `first + i * step`, `i < n`; `Err(i)` at the first one
/// past the end of `data`.
#[inline(always)]
fn each<T: Raw>(
    data: &[u8],
    first: usize,
    step: usize,
    n: usize,
    big: bool,
    mut f: impl FnMut(usize, T),
) -> Result<(), usize> {
    for i in 0..n {
        let pos = first + i * step;
        let Some(b) = data.get(pos..pos + T::N) else {
            return Err(i);
        };
        f(i, T::get(b, big));
    }
    Ok(())
}

/// PCL's packed colour `0xAARRGGBB` as bytes.
#[inline]
fn unpack(bits: u32) -> [u8; 3] {
    [(bits >> 16) as u8, (bits >> 8) as u8, bits as u8]
}

/// What a property is for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Role {
    /// Coordinate 0..3 (x, y, z).
    Pos(u8),
    /// Normal component 0..3.
    Normal(u8),
    /// Colour channel 0..3 (r, g, b) and how to map the stored value to 0..255.
    Color(u8, ColorScale),
    /// PCL's packed colour: 32 bits `0xAARRGGBB`, stored as a float or an unsigned int.
    Packed,
    /// Kept as the f32 scalar attribute with this index in [`Layout::scalar_names`].
    Scalar(usize),
    /// Decoded for its size only.
    Skip,
}

/// How a stored colour channel maps to a byte.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ColorScale {
    /// 8-bit integers: as they are (clamped).
    Byte,
    /// 16-bit integers: 0..65535 to 0..255.
    Word,
    /// Floating point 0..1 (Open3D's convention): times 255, rounded, clamped.
    Unit,
}

impl ColorScale {
    pub fn for_type(num: Num) -> Self {
        match num {
            Num::U16 | Num::I16 => ColorScale::Word,
            n if n.is_float() => ColorScale::Unit,
            _ => ColorScale::Byte,
        }
    }

    #[inline]
    pub fn byte(self, v: f64) -> u8 {
        let b = match self {
            ColorScale::Byte => v,
            ColorScale::Word => v / 257.0,
            ColorScale::Unit => v * 255.0,
        };
        // Round half up without libm's `round`; NaN stays NaN through clamp and `as` maps it
        // to 0; clamping first makes 300 saturate to 255.
        (b.clamp(0.0, 255.0) + 0.5) as u8
    }
}

/// The role a property name plays, by the names PLY, PCD, Open3D and PCL use.
fn role_of(name: &str) -> Option<(usize, u8)> {
    // (group, component): group 0 position, 1 normal, 2 colour, 3 packed colour.
    Some(match name.to_ascii_lowercase().as_str() {
        "x" => (0, 0),
        "y" => (0, 1),
        "z" => (0, 2),
        "nx" | "normal_x" | "normalx" => (1, 0),
        "ny" | "normal_y" | "normaly" => (1, 1),
        "nz" | "normal_z" | "normalz" => (1, 2),
        "red" | "r" | "diffuse_red" => (2, 0),
        "green" | "g" | "diffuse_green" => (2, 1),
        "blue" | "b" | "diffuse_blue" => (2, 2),
        "rgb" | "rgba" => (3, 0),
        _ => return None,
    })
}

/// How the properties of one record become cloud attributes.
#[derive(Debug, Clone)]
pub struct Layout {
    /// One role per property, in file order.
    pub roles: Vec<Role>,
    pub scalar_names: Vec<String>,
    pub normals: bool,
    pub colors: bool,
    /// Properties not loaded (duplicates, incomplete normal or colour triples turn into
    /// scalars instead and are not listed).
    pub ignored: Vec<String>,
}

impl Layout {
    /// Assign roles to `(name, type)` properties. A property with `None` type cannot be
    /// decoded (a list, a multi-count field) and is skipped. Errors when x, y or z is missing.
    pub fn new(props: &[(String, Option<Num>)]) -> Result<Self, String> {
        let mut seen = [[None::<usize>; 3]; 4];
        for (i, (name, num)) in props.iter().enumerate() {
            if num.is_none() {
                continue;
            }
            if let Some((g, c)) = role_of(name) {
                if g == 3 && num.is_some_and(|n| n.size() != 4) {
                    continue;
                }
                let slot = &mut seen[g][c as usize];
                if slot.is_none() {
                    *slot = Some(i);
                }
            }
        }
        if seen[0].iter().any(Option::is_none) {
            return Err("properties x, y and z".to_string());
        }
        let normals = seen[1].iter().all(Option::is_some);
        let colors = seen[2].iter().all(Option::is_some);
        // A packed rgb field only counts when there are no separate channels.
        let packed = !colors && seen[3][0].is_some();
        let mut roles = Vec::with_capacity(props.len());
        let mut scalar_names: Vec<String> = Vec::new();
        // A set beside the list: a header with 10^5 properties must not cost 10^10 compares.
        let mut scalar_set: HashSet<&str> = HashSet::new();
        let mut ignored = Vec::new();
        for (i, (name, num)) in props.iter().enumerate() {
            let Some(num) = num else {
                ignored.push(name.clone());
                roles.push(Role::Skip);
                continue;
            };
            let primary = |g: usize, c: u8| seen[g][c as usize] == Some(i);
            let pick = |g: usize, c: u8, role: Role| if primary(g, c) { role } else { Role::Skip };
            let role = match role_of(name) {
                Some((0, c)) => pick(0, c, Role::Pos(c)),
                Some((1, c)) if normals => pick(1, c, Role::Normal(c)),
                Some((2, c)) if colors => pick(2, c, Role::Color(c, ColorScale::for_type(*num))),
                Some((3, 0)) if packed && num.size() == 4 => pick(3, 0, Role::Packed),
                _ if name == "_" => Role::Skip, // PCL padding
                _ if !scalar_set.insert(name.as_str()) => Role::Skip,
                _ => {
                    scalar_names.push(name.clone());
                    Role::Scalar(scalar_names.len() - 1)
                }
            };
            if role == Role::Skip && name != "_" {
                ignored.push(format!("{name} (duplicate)"));
            }
            roles.push(role);
        }
        Ok(Self {
            roles,
            scalar_names,
            normals,
            colors: colors || packed,
            ignored,
        })
    }

    /// Space-separated names of the loaded attributes, for the format description.
    pub fn describe(&self) -> String {
        let mut s = vec!["x y z".to_string()];
        if self.normals {
            s.push("normals".into());
        }
        if self.colors {
            s.push("colours".into());
        }
        s.extend(self.scalar_names.iter().cloned());
        s.join(", ")
    }
}

/// One record being decoded.
#[derive(Debug, Clone, Copy, Default)]
pub struct Rec {
    p: [f64; 3],
    n: [f32; 3],
    c: [u8; 3],
}

/// Decoded records, column by column.
#[derive(Debug, Default)]
pub struct Sink {
    pub points: Vec<Point3<f32>>,
    pub normals: Vec<Vector3<f32>>,
    pub colors: Vec<[u8; 3]>,
    pub scalars: Vec<Vec<f32>>,
    /// The positions of a [`Sink::zeroed`] sink, allocated where the cloud will keep them
    /// (moving a 12 MB `Vec` into an `Arc` would copy it); `points` is then empty.
    shared: Option<Arc<[Point3<f32>]>>,
    normals_on: bool,
    colors_on: bool,
    scale: f64,
}

impl Sink {
    /// An empty sink for `layout`, with room for `cap` records; positions are multiplied by
    /// `scale`.
    pub fn new(layout: &Layout, cap: usize, scale: f64) -> Self {
        let cap_if = |on: bool| if on { cap } else { 0 };
        Self {
            points: Vec::with_capacity(cap),
            normals: Vec::with_capacity(cap_if(layout.normals)),
            colors: Vec::with_capacity(cap_if(layout.colors)),
            scalars: layout
                .scalar_names
                .iter()
                .map(|_| Vec::with_capacity(cap))
                .collect(),
            shared: None,
            normals_on: layout.normals,
            colors_on: layout.colors,
            scale,
        }
    }

    pub fn len(&self) -> usize {
        self.shared.as_ref().map_or(self.points.len(), |s| s.len())
    }

    /// Mark [`Sink::colors`] as filled (a reader that sets the colours itself).
    pub fn enable_colors(&mut self) {
        self.colors_on = true;
    }

    /// Store value `v` of a property with role `role` into the current record.
    #[inline]
    pub fn set(&mut self, rec: &mut Rec, role: Role, v: f64) {
        match role {
            Role::Pos(c) => rec.p[c as usize % 3] = v,
            Role::Normal(c) => rec.n[c as usize % 3] = v as f32,
            Role::Color(c, s) => rec.c[c as usize % 3] = s.byte(v),
            Role::Packed => self.set_packed(rec, v as u32),
            Role::Scalar(k) => {
                if let Some(col) = self.scalars.get_mut(k) {
                    col.push(v as f32)
                }
            }
            Role::Skip => {}
        }
    }

    /// Store a packed colour `0xAARRGGBB`.
    #[inline]
    pub fn set_packed(&mut self, rec: &mut Rec, bits: u32) {
        rec.c = unpack(bits);
    }

    /// A sink of `n` zeroed records, to be filled column by column with [`Sink::column`].
    pub fn zeroed(layout: &Layout, n: usize, scale: f64) -> Self {
        let if_on = |on: bool| if on { n } else { 0 };
        Self {
            points: Vec::new(),
            // `repeat_n` has an exact length, so this allocates the `Arc` once and fills it.
            shared: Some(std::iter::repeat_n(Point3::origin(), n).collect()),
            normals: vec![Vector3::zeros(); if_on(layout.normals)],
            colors: vec![[0; 3]; if_on(layout.colors)],
            scalars: layout.scalar_names.iter().map(|_| vec![0.0; n]).collect(),
            normals_on: layout.normals,
            colors_on: layout.colors,
            scale,
        }
    }

    /// Mutable windows of `chunk` records onto this sink's arrays, for filling a
    /// [`Sink::zeroed`] sink in parallel without copying.
    pub fn views(&mut self, chunk: usize) -> Vec<View<'_>> {
        let chunk = chunk.max(1);
        let k = self.len().div_ceil(chunk);
        let scale = self.scale;
        // The Arc was made by `zeroed` and never shared, so `get_mut` always succeeds.
        let points = match self.shared.as_mut().and_then(Arc::get_mut) {
            Some(s) => s,
            None => &mut self.points[..],
        };
        let mut pts = points.chunks_mut(chunk);
        let mut nrm = self.normals.chunks_mut(chunk);
        let mut col = self.colors.chunks_mut(chunk);
        let mut sc: Vec<_> = self
            .scalars
            .iter_mut()
            .map(|s| s.chunks_mut(chunk))
            .collect();
        (0..k)
            .map(|_| View {
                points: pts.next().unwrap_or_default(),
                normals: nrm.next().unwrap_or_default(),
                colors: col.next().unwrap_or_default(),
                scalars: sc
                    .iter_mut()
                    .map(|it| it.next().unwrap_or_default())
                    .collect(),
                scale,
            })
            .collect()
    }

    /// The last record's position (scaled), for a non-finite point's message; 0s if none.
    pub fn last_point(&self) -> [f64; 3] {
        self.points
            .last()
            .map(|p| [p.x as f64, p.y as f64, p.z as f64])
            .unwrap_or_default()
    }

    /// Close the record; returns whether its position is finite.
    #[inline]
    pub fn finish(&mut self, rec: &Rec) -> bool {
        let s = self.scale;
        let p = Point3::new(
            (rec.p[0] * s) as f32,
            (rec.p[1] * s) as f32,
            (rec.p[2] * s) as f32,
        );
        let finite = p.x.is_finite() && p.y.is_finite() && p.z.is_finite();
        self.points.push(p);
        if self.normals_on {
            self.normals.push(Vector3::from(rec.n));
        }
        if self.colors_on {
            self.colors.push(rec.c);
        }
        finite
    }

    /// Append `other` (decoded from the following records).
    pub fn append(&mut self, mut other: Sink) {
        self.points.append(&mut other.points);
        self.normals.append(&mut other.normals);
        self.colors.append(&mut other.colors);
        for (a, b) in self.scalars.iter_mut().zip(other.scalars.iter_mut()) {
            a.append(b);
        }
    }

    /// Concatenate chunk results in order; the first error (in file order) wins.
    pub fn concat(parts: Vec<Result<Sink, Fault>>) -> Result<Sink, Fault> {
        let mut it = parts.into_iter();
        let mut first = match it.next() {
            Some(r) => r?,
            None => return Ok(Sink::default()),
        };
        let mut rest = Vec::new();
        for p in it {
            rest.push(p?);
        }
        let more = rest.iter().map(Sink::len).sum::<usize>();
        first.points.reserve(more);
        if first.normals_on {
            first.normals.reserve(more);
        }
        if first.colors_on {
            first.colors.reserve(more);
        }
        for col in &mut first.scalars {
            col.reserve(more);
        }
        for p in rest {
            first.append(p);
        }
        Ok(first)
    }

    /// The cloud, with scalars named by `layout`.
    pub fn into_cloud(self, layout: &Layout) -> Result<PointCloud, CloudError> {
        let mut cloud = match self.shared {
            Some(points) => PointCloud::from_shared_points(points),
            None => PointCloud::from_points(self.points),
        };
        if self.normals_on {
            cloud = cloud.with_normals(self.normals)?;
        }
        if self.colors_on {
            cloud = cloud.with_colors(self.colors)?;
        }
        for (name, values) in layout.scalar_names.iter().zip(self.scalars) {
            cloud = cloud.add_scalar(name, values)?;
        }
        Ok(cloud)
    }
}

/// The offset of x when a record holds x, y, z as consecutive `f32` values (the layout of
/// every PLY and PCD writer we know), given `(offset, type, role)` of the decoded properties.
pub fn xyz_f32_offset(ops: impl Iterator<Item = (usize, Num, Role)> + Clone) -> Option<usize> {
    let at = |c: u8| {
        ops.clone()
            .find(|&(_, _, r)| r == Role::Pos(c))
            .filter(|&(_, n, _)| n == Num::F32)
            .map(|(o, _, _)| o)
    };
    let x = at(0)?;
    (at(1)? == x + 4 && at(2)? == x + 8).then_some(x)
}

/// A window of records in a [`Sink::zeroed`] sink (see [`Sink::views`]).
pub struct View<'a> {
    points: &'a mut [Point3<f32>],
    normals: &'a mut [Vector3<f32>],
    colors: &'a mut [[u8; 3]],
    scalars: Vec<&'a mut [f32]>,
    scale: f64,
}

impl View<'_> {
    /// Decode one property for every record of this view: record `i`'s value is
    /// at `data[first + i * step..]`. One tight loop per (type, role): binary files decode at
    /// memory speed. `Err(i)` if record `i`'s value lies past the end of `data`.
    pub fn column(
        &mut self,
        data: &[u8],
        first: usize,
        step: usize,
        num: Num,
        role: Role,
        big: bool,
    ) -> Result<(), usize> {
        let n = self.points.len();
        let s = self.scale;
        if role == Role::Packed {
            let cols = &mut self.colors;
            return each::<u32>(data, first, step, n, big, |i, b| {
                if let Some(c) = cols.get_mut(i) {
                    *c = unpack(b)
                }
            });
        }
        macro_rules! go {
            ($t:ty) => {
                match role {
                    Role::Pos(c) => {
                        let (pts, c) = (&mut self.points, c as usize % 3);
                        each::<$t>(data, first, step, n, big, |i, v| {
                            if let Some(p) = pts.get_mut(i) {
                                p.coords[c] = (v.f() * s) as f32
                            }
                        })
                    }
                    Role::Normal(c) => {
                        let (nrm, c) = (&mut self.normals, c as usize % 3);
                        each::<$t>(data, first, step, n, big, |i, v| {
                            if let Some(m) = nrm.get_mut(i) {
                                m[c] = v.f() as f32
                            }
                        })
                    }
                    Role::Color(c, scale) => {
                        let (cols, c) = (&mut self.colors, c as usize % 3);
                        each::<$t>(data, first, step, n, big, |i, v| {
                            if let Some(k) = cols.get_mut(i) {
                                k[c] = scale.byte(v.f())
                            }
                        })
                    }
                    Role::Scalar(k) => match self.scalars.get_mut(k) {
                        Some(col) => each::<$t>(data, first, step, n, big, |i, v| {
                            if let Some(x) = col.get_mut(i) {
                                *x = v.f() as f32
                            }
                        }),
                        None => Ok(()),
                    },
                    Role::Packed | Role::Skip => Ok(()),
                }
            };
        }
        match num {
            Num::I8 => go!(i8),
            Num::U8 => go!(u8),
            Num::I16 => go!(i16),
            Num::U16 => go!(u16),
            Num::I32 => go!(i32),
            Num::U32 => go!(u32),
            Num::I64 => go!(i64),
            Num::U64 => go!(u64),
            Num::F32 => go!(f32),
            Num::F64 => go!(f64),
        }
    }

    /// Decode the positions of every record of this view when x, y and z are three
    /// consecutive `f32` values, x at `data[first + i * step..]`: one pass over the records
    /// instead of three strided ones (see [`xyz_f32_offset`]). `Err(i)` if record `i` lies
    /// past the end of `data`.
    pub fn positions_f32(
        &mut self,
        data: &[u8],
        first: usize,
        step: usize,
        big: bool,
    ) -> Result<(), usize> {
        let s = self.scale;
        let rd = |b: &[u8], k: usize| f32::get(&b[4 * k..4 * k + 4], big);
        let tail = data.get(first..).unwrap_or_default();
        for (i, p) in self.points.iter_mut().enumerate() {
            let at = i * step;
            let Some(b) = tail.get(at..at + 12) else {
                return Err(i);
            };
            let (x, y, z) = (rd(b, 0), rd(b, 1), rd(b, 2));
            // f32 -> f64 -> f32 is exact, so a unit scale needs no arithmetic.
            *p = if s == 1.0 {
                Point3::new(x, y, z)
            } else {
                let m = |v: f32| (f64::from(v) * s) as f32;
                Point3::new(m(x), m(y), m(z))
            };
        }
        Ok(())
    }

    /// The first record whose position is not finite.
    pub fn first_non_finite(&self) -> Option<usize> {
        self.points
            .iter()
            .position(|p| !(p.x.is_finite() && p.y.is_finite() && p.z.is_finite()))
    }

    /// Position `k` (scaled), for messages.
    pub fn point(&self, k: usize) -> [f64; 3] {
        self.points
            .get(k)
            .map(|p| [p.x as f64, p.y as f64, p.z as f64])
            .unwrap_or_default()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn props(names: &[&str]) -> Vec<(String, Option<Num>)> {
        names
            .iter()
            .map(|n| (n.to_string(), Some(Num::F32)))
            .collect()
    }

    #[test]
    fn roles_by_name() {
        let l = Layout::new(&props(&["x", "y", "z", "nx", "ny", "nz", "curvature"])).unwrap();
        assert!(l.normals && !l.colors);
        assert_eq!(l.roles[3], Role::Normal(0));
        assert_eq!(l.roles[6], Role::Scalar(0));
        assert_eq!(l.scalar_names, vec!["curvature"]);
    }

    #[test]
    fn incomplete_normals_become_scalars_and_missing_z_is_an_error() {
        let l = Layout::new(&props(&["x", "y", "z", "nx"])).unwrap();
        assert!(!l.normals);
        assert_eq!(l.scalar_names, vec!["nx"]);
        assert_eq!(
            Layout::new(&props(&["x", "y", "w"])).unwrap_err(),
            "properties x, y and z"
        );
    }

    #[test]
    fn colour_scales() {
        assert_eq!(ColorScale::Byte.byte(300.0), 255);
        assert_eq!(ColorScale::Unit.byte(0.5), 128);
        assert_eq!(ColorScale::Word.byte(65535.0), 255);
        assert_eq!(ColorScale::Unit.byte(f64::NAN), 0);
    }

    #[test]
    fn reads_are_bounds_checked() {
        let d = [1u8, 0, 0, 0, 0, 0, 0x80, 0x3f];
        assert_eq!(Num::U32.read(&d, 0, false), Some(1.0));
        assert_eq!(Num::F32.read(&d, 4, false), Some(1.0));
        assert_eq!(Num::F32.read(&d, 5, false), None);
        assert_eq!(Num::F64.read(&d, usize::MAX, false), None);
        assert_eq!(Num::I16.read(&[0xff, 0xfe], 0, true), Some(-2.0));
    }
}
