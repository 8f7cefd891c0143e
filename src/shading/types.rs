//! Shading-language types and constant values (RenderMan Interface 3.2 §11).
//!
//! A shade-tree value is a `float`, a `color`, one of the three geometric triples
//! (`point`, `vector`, `normal`) or a `string`. At run time the four triples are all
//! three lanes of f32 (structure of arrays); the distinction only matters to the
//! type checker, which follows the shading language: a float promotes to any triple,
//! the geometric triples convert into one another, but a colour never silently
//! becomes a direction (or back), and nothing narrows a triple to a float.

use std::fmt;
use std::sync::Arc;

use glam::Vec3;

/// A shade-tree value type.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum ShaderType {
    Float,
    Color,
    Point,
    Vector,
    Normal,
    String,
    /// A list of floats (`float[]`): a constant, for inputs such as Cook–Torrance's
    /// roughness values.
    FloatList,
}

impl ShaderType {
    pub const NAMES: &'static [&'static str] = &[
        "float", "color", "point", "vector", "normal", "string", "float[]",
    ];

    pub fn from_name(name: &str) -> Option<ShaderType> {
        Some(match name {
            "float" => ShaderType::Float,
            "color" => ShaderType::Color,
            "point" => ShaderType::Point,
            "vector" => ShaderType::Vector,
            "normal" => ShaderType::Normal,
            "string" => ShaderType::String,
            "float[]" => ShaderType::FloatList,
            _ => return None,
        })
    }

    pub fn name(self) -> &'static str {
        match self {
            ShaderType::Float => "float",
            ShaderType::Color => "color",
            ShaderType::Point => "point",
            ShaderType::Vector => "vector",
            ShaderType::Normal => "normal",
            ShaderType::String => "string",
            ShaderType::FloatList => "float[]",
        }
    }

    /// Lanes at run time: 1 for float, 3 for the triples, 0 for strings and lists
    /// (which are compile-time constants only).
    pub fn lanes(self) -> usize {
        match self {
            ShaderType::Float => 1,
            ShaderType::String | ShaderType::FloatList => 0,
            _ => 3,
        }
    }

    pub fn is_triple(self) -> bool {
        self.lanes() == 3
    }

    pub fn is_geometric(self) -> bool {
        matches!(
            self,
            ShaderType::Point | ShaderType::Vector | ShaderType::Normal
        )
    }

    /// Can a value of type `self` feed an input of type `to`?
    pub fn converts_to(self, to: ShaderType) -> bool {
        self == to
            || (self == ShaderType::Float && (to.is_triple() || to == ShaderType::FloatList))
            || (self.is_geometric() && to.is_geometric())
    }
}

impl fmt::Display for ShaderType {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// A compile-time constant.
#[derive(Clone, Debug, PartialEq)]
pub enum Value {
    Float(f32),
    /// A triple of the given type (colour or geometric).
    Triple(ShaderType, Vec3),
    Str(Arc<str>),
    List(Arc<[f32]>),
}

impl Value {
    pub fn ty(&self) -> ShaderType {
        match self {
            Value::Float(_) => ShaderType::Float,
            Value::Triple(t, _) => *t,
            Value::Str(_) => ShaderType::String,
            Value::List(_) => ShaderType::FloatList,
        }
    }

    /// The value converted to `to` (see [`ShaderType::converts_to`]); `None` if it
    /// does not convert.
    pub fn convert(&self, to: ShaderType) -> Option<Value> {
        if !self.ty().converts_to(to) {
            return None;
        }
        if let (Value::Float(x), ShaderType::FloatList) = (self, to) {
            return Some(Value::List(Arc::from([*x].as_slice())));
        }
        Some(match (self, to) {
            (Value::Float(x), t) if t.is_triple() => Value::Triple(t, Vec3::splat(*x)),
            (Value::Triple(_, v), t) => Value::Triple(t, *v),
            (v, _) => v.clone(),
        })
    }

    pub fn as_float(&self) -> Option<f32> {
        match self {
            Value::Float(x) => Some(*x),
            _ => None,
        }
    }

    pub fn as_triple(&self) -> Option<Vec3> {
        match self {
            Value::Triple(_, v) => Some(*v),
            Value::Float(x) => Some(Vec3::splat(*x)),
            Value::Str(_) | Value::List(_) => None,
        }
    }

    pub fn as_str(&self) -> Option<&str> {
        match self {
            Value::Str(s) => Some(s),
            _ => None,
        }
    }
}

impl fmt::Display for Value {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Value::Float(x) => write!(f, "{x}"),
            Value::Triple(t, v) => write!(f, "{t} ({}, {}, {})", v.x, v.y, v.z),
            Value::Str(s) => write!(f, "\"{s}\""),
            Value::List(l) => write!(f, "{l:?}"),
        }
    }
}

/// The four kinds of shader (RenderMan Interface §9): what a graph computes and
/// which outputs its output node must have.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum ShaderKind {
    /// Outputs Ci (premultiplied by opacity) and Oi.
    Surface,
    /// Outputs the displaced P and its normal N.
    Displacement,
    /// Outputs the light arriving at the shaded point (Cl) and, through its output
    /// node, where it comes from.
    Light,
    /// Outputs Ci and Oi after the surface (fog, depth cueing).
    Atmosphere,
}

impl ShaderKind {
    pub fn from_name(name: &str) -> Option<ShaderKind> {
        Some(match name {
            "surface" => ShaderKind::Surface,
            "displacement" => ShaderKind::Displacement,
            "light" => ShaderKind::Light,
            "atmosphere" => ShaderKind::Atmosphere,
            _ => return None,
        })
    }

    pub fn name(self) -> &'static str {
        match self {
            ShaderKind::Surface => "surface",
            ShaderKind::Displacement => "displacement",
            ShaderKind::Light => "light",
            ShaderKind::Atmosphere => "atmosphere",
        }
    }
}

impl fmt::Display for ShaderKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn conversions_follow_the_shading_language() {
        use ShaderType::*;
        assert!(Float.converts_to(Color));
        assert!(Float.converts_to(Normal));
        assert!(Point.converts_to(Vector));
        assert!(Normal.converts_to(Point));
        assert!(!Color.converts_to(Vector));
        assert!(!Vector.converts_to(Color));
        assert!(!Color.converts_to(Float));
        assert!(!String.converts_to(Float));
        assert!(!Float.converts_to(String));
        assert_eq!(
            Value::Float(2.0).convert(Color),
            Some(Value::Triple(Color, Vec3::splat(2.0)))
        );
        assert_eq!(Value::Triple(Color, Vec3::ONE).convert(Point), None);
    }
}
