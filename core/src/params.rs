//! The [`stage_params!`](crate::stage_params) macro: one declaration gives a stage its
//! parameter struct (serde, `deny_unknown_fields`, defaults), its documentation with units, and
//! its registry entry (metadata plus the function that makes the stage from JSON parameters), so
//! a stage is registered in one place.

/// Turns a parameter default as written (`1.0`, `"radius"`, `None`) into the field's type.
pub trait FromDefault<D> {
    fn from_default(d: D) -> Self;
}

impl<T> FromDefault<T> for T {
    fn from_default(d: T) -> Self {
        d
    }
}

impl FromDefault<&'static str> for String {
    fn from_default(d: &'static str) -> Self {
        d.to_string()
    }
}

impl FromDefault<f64> for crate::spacing::Length {
    fn from_default(d: f64) -> Self {
        Self::Mm(d)
    }
}

impl FromDefault<&'static str> for crate::spacing::Length {
    fn from_default(d: &'static str) -> Self {
        crate::spacing::parse(d).unwrap_or(Self::Auto)
    }
}

/// The values a numeric parameter may take, declared next to it in [`crate::stage_params!`]
/// (`range > 0.0`, `range >= 1`, `range in 0.0..=1.0`, `range in 0.0..90.0`) and shown by `seamflow stages`.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Range {
    pub min: Option<f64>,
    /// `min` itself is excluded (`> min`).
    pub min_exclusive: bool,
    pub max: Option<f64>,
    /// `max` itself is excluded (`< max`).
    pub max_exclusive: bool,
}

impl Range {
    const ANY: Range = Range {
        min: None,
        min_exclusive: false,
        max: None,
        max_exclusive: false,
    };
    pub const fn gt(min: f64) -> Self {
        Range {
            min: Some(min),
            min_exclusive: true,
            ..Self::ANY
        }
    }
    pub const fn ge(min: f64) -> Self {
        Range {
            min: Some(min),
            ..Self::ANY
        }
    }
    pub const fn lt(max: f64) -> Self {
        Range {
            max: Some(max),
            max_exclusive: true,
            ..Self::ANY
        }
    }
    pub const fn le(max: f64) -> Self {
        Range {
            max: Some(max),
            ..Self::ANY
        }
    }
    /// `min ..= max`, both ends included.
    pub const fn between(min: f64, max: f64) -> Self {
        Range {
            min: Some(min),
            max: Some(max),
            ..Self::ANY
        }
    }
    /// `min .. max`: `min` included, `max` excluded.
    pub const fn below(min: f64, max: f64) -> Self {
        Range {
            min: Some(min),
            max: Some(max),
            max_exclusive: true,
            ..Self::ANY
        }
    }

    /// Whether `v` is inside (NaN and infinities never are: no parameter means them).
    pub fn contains(&self, v: f64) -> bool {
        v.is_finite()
            && self
                .min
                .is_none_or(|m| if self.min_exclusive { v > m } else { v >= m })
            && self
                .max
                .is_none_or(|m| if self.max_exclusive { v < m } else { v <= m })
    }

    /// Why `v` is out of range (`must be > 0 mm, got -1`), or None.
    pub fn violation(&self, v: f64, unit: &str) -> Option<String> {
        let unit = if unit.is_empty() {
            String::new()
        } else {
            format!(" {unit}")
        };
        (!self.contains(v)).then(|| format!("must be {self}{unit}, got {v}"))
    }

    /// [`Self::violation`] as the registry's parameter error (`parameter `leaf`: must be ...`),
    /// so a graph error points at the parameter's line.
    pub fn check(&self, name: &str, v: f64, unit: &str) -> Result<(), String> {
        match self.violation(v, unit) {
            Some(msg) => Err(format!("parameter `{name}`: {msg}")),
            None => Ok(()),
        }
    }
}

impl std::fmt::Display for Range {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match (self.min, self.max) {
            (Some(lo), Some(hi)) => {
                let l = if self.min_exclusive { '(' } else { '[' };
                let r = if self.max_exclusive { ')' } else { ']' };
                write!(f, "in {l}{lo}, {hi}{r}")
            }
            (Some(lo), None) => write!(f, "{} {lo}", if self.min_exclusive { ">" } else { "≥" }),
            (None, Some(hi)) => write!(f, "{} {hi}", if self.max_exclusive { "<" } else { "≤" }),
            (None, None) => write!(f, "any number"),
        }
    }
}

/// A parameter type a declared [`Range`] applies to: numbers, and `Option`s of them (checked
/// only when set).
pub trait InRange {
    fn check_range(&self, name: &str, unit: &str, range: Range) -> Result<(), String>;
}

macro_rules! in_range_as_f64 {
    ($($t:ty),*) => {$(
        impl InRange for $t {
            fn check_range(&self, name: &str, unit: &str, range: Range) -> Result<(), String> {
                range.check(name, *self as f64, unit)
            }
        }
    )*};
}
in_range_as_f64!(f64, f32, usize, u32, u64, i32, i64);

impl<T: InRange> InRange for Option<T> {
    fn check_range(&self, name: &str, unit: &str, range: Range) -> Result<(), String> {
        match self {
            Some(v) => v.check_range(name, unit, range),
            None => Ok(()),
        }
    }
}

/// The range declared for a parameter, if any (the macro's optional `range` as a value).
#[doc(hidden)]
pub fn declared(r: &[Range]) -> Option<Range> {
    r.first().copied()
}

/// A range as written after `range` in [`crate::stage_params!`].
#[doc(hidden)]
#[macro_export]
macro_rules! __param_range {
    (> $lo:literal) => {
        $crate::params::Range::gt($lo as f64)
    };
    (>= $lo:literal) => {
        $crate::params::Range::ge($lo as f64)
    };
    (< $hi:literal) => {
        $crate::params::Range::lt($hi as f64)
    };
    (<= $hi:literal) => {
        $crate::params::Range::le($hi as f64)
    };
    (in $lo:literal ..= $hi:literal) => {
        $crate::params::Range::between($lo as f64, $hi as f64)
    };
    (in $lo:literal .. $hi:literal) => {
        $crate::params::Range::below($lo as f64, $hi as f64)
    };
}

/// Declare a stage's parameters.
///
/// ```ignore
/// stage_params! {
///     /// Voxel-grid downsampling (PCL `VoxelGrid`): one point per occupied voxel.
///     pub struct VoxelGrid {
///         /// Edge length of a cubic voxel.
///         leaf: f64 = 1.0, unit "mm" range > 0.0,
///         /// Drop voxels with fewer points.
///         min_points_per_voxel: usize = 1, unit "" range >= 1,
///         /// Share of points kept (only when set).
///         keep: Option<f64> = None, unit "" range in 0.0..=1.0,
///     }
/// }
/// impl Stage for VoxelGrid { ... }
/// ```
/// The stage's name in graph files is the struct's name. A `range` (`> x`, `>= x`, `< x`,
/// `<= x`, `in lo..=hi`, `in lo..hi`) is checked when the stage is made, before its own `validate` (which
/// keeps the checks that involve several parameters); NaN and infinities are always out.
#[macro_export]
macro_rules! stage_params {
    (
        $(#[doc = $doc:literal])*
        pub struct $name:ident {
            $(
                $(#[doc = $fdoc:literal])*
                $field:ident : $ty:ty = $default:expr, unit $unit:literal
                $(range $op:tt $lo:literal $(..= $hi:literal)? $(.. $hx:literal)?)?
            ),* $(,)?
        }
    ) => {
        $(#[doc = $doc])*
        #[derive(Debug, Clone, PartialEq, ::serde::Serialize, ::serde::Deserialize)]
        #[serde(deny_unknown_fields, default)]
        pub struct $name {
            $( $(#[doc = $fdoc])* pub $field: $ty, )*
        }

        impl ::core::default::Default for $name {
            fn default() -> Self {
                Self {
                    $( $field: <$ty as $crate::params::FromDefault<_>>::from_default($default), )*
                }
            }
        }

        impl $crate::stage::StageParams for $name {
            const NAME: &'static str = stringify!($name);
            fn doc() -> String {
                $crate::params::join_doc(&[$($doc),*])
            }
            fn param_specs() -> Vec<$crate::stage::ParamSpec> {
                let d = <Self as ::core::default::Default>::default();
                vec![
                    $(
                        $crate::stage::ParamSpec {
                            name: stringify!($field).to_string(),
                            ty: stringify!($ty).replace(' ', ""),
                            default: $crate::__private::serde_json::to_value(&d.$field)
                                .unwrap_or($crate::__private::serde_json::Value::Null),
                            unit: $unit.to_string(),
                            range: $crate::params::declared(&[
                                $( $crate::__param_range!($op $lo $(..= $hi)? $(.. $hx)?) )?
                            ]),
                            doc: $crate::params::join_doc(&[$($fdoc),*]),
                        },
                    )*
                ]
            }
            fn check_ranges(&self) -> Result<(), String> {
                $($(
                    $crate::params::InRange::check_range(
                        &self.$field,
                        stringify!($field),
                        $unit,
                        $crate::__param_range!($op $lo $(..= $hi)? $(.. $hx)?),
                    )?;
                )?)*
                Ok(())
            }
        }

        $crate::__private::inventory::submit! {
            $crate::registry::BuiltinStage::of::<$name>()
        }
    };
}

/// Join `///` doc lines into one paragraph string.
pub fn join_doc(lines: &[&str]) -> String {
    lines
        .iter()
        .map(|l| l.trim())
        .collect::<Vec<_>>()
        .join(" ")
        .trim()
        .to_string()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ranges_say_bound_unit_and_value() {
        assert_eq!(
            Range::gt(0.0).check("leaf", -1.0, "mm"),
            Err("parameter `leaf`: must be > 0 mm, got -1".to_string())
        );
        assert_eq!(
            Range::ge(3.0).violation(2.0, "").as_deref(),
            Some("must be ≥ 3, got 2")
        );
        assert_eq!(
            Range::below(0.0, 90.0).violation(90.0, "deg").as_deref(),
            Some("must be in [0, 90) deg, got 90")
        );
        assert!(Range::between(0.0, 1.0).contains(1.0));
        assert!(!Range::between(0.0, 1.0).contains(1.5));
        assert!(!Range::lt(1.0).contains(1.0) && Range::le(1.0).contains(1.0));
    }

    #[test]
    fn non_finite_values_are_out_of_every_range() {
        assert!(!Range::ge(0.0).contains(f64::NAN));
        assert!(!Range::gt(0.0).contains(f64::INFINITY));
        assert!(Range::gt(0.0).violation(f64::NAN, "mm").is_some());
    }

    #[test]
    fn options_are_checked_only_when_set() {
        let r = Range::between(0.0, 1.0);
        assert_eq!(None::<f64>.check_range("t", "", r), Ok(()));
        assert_eq!(Some(0.5).check_range("t", "", r), Ok(()));
        assert_eq!(
            Some(2.0).check_range("t", "", r),
            Err("parameter `t`: must be in [0, 1], got 2".to_string())
        );
        assert_eq!(
            3usize.check_range("k", "", Range::ge(4.0)),
            Err("parameter `k`: must be ≥ 4, got 3".to_string())
        );
    }
}
