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

/// Declare a stage's parameters.
///
/// ```ignore
/// stage_params! {
///     /// Voxel-grid downsampling (PCL `VoxelGrid`): one point per occupied voxel.
///     pub struct VoxelGrid {
///         /// Edge length of a cubic voxel.
///         leaf: f64 = 1.0, unit "mm",
///     }
/// }
/// impl Stage for VoxelGrid { ... }
/// ```
/// The stage's name in graph files is the struct's name.
#[macro_export]
macro_rules! stage_params {
    (
        $(#[doc = $doc:literal])*
        pub struct $name:ident {
            $(
                $(#[doc = $fdoc:literal])*
                $field:ident : $ty:ty = $default:expr, unit $unit:literal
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
                            doc: $crate::params::join_doc(&[$($fdoc),*]),
                        },
                    )*
                ]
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
