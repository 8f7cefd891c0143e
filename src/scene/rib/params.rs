//! Parameter lists and their declarations (RenderMan Interface 3.2, §3.1 "Parameter
//! lists" and `RiDeclare`).
//!
//! Every parameter has a storage class and a type: `"uniform float Ks"`,
//! `"varying color Cs"`, `"vertex point P"`. A name is declared with `Declare`, by
//! an inline declaration in the list itself, by the standard predeclarations
//! (`P`, `N`, `Cs`, `st`, …), or — for shader parameters — by the shader's own
//! parameter types. The class says how many values a primitive needs (one per
//! primitive, per face, per corner of the parametric grid, per control point, per
//! face corner); [`Decl::count`] turns that into a count of numbers.

use super::lexer::Pos;

/// Storage class of a primitive variable.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Class {
    Constant,
    Uniform,
    Varying,
    Vertex,
    FaceVarying,
}

impl Class {
    fn from_name(s: &str) -> Option<Class> {
        Some(match s {
            "constant" => Class::Constant,
            "uniform" => Class::Uniform,
            "varying" => Class::Varying,
            "vertex" => Class::Vertex,
            "facevarying" | "facevertex" => Class::FaceVarying,
            _ => return None,
        })
    }

    pub fn name(self) -> &'static str {
        match self {
            Class::Constant => "constant",
            Class::Uniform => "uniform",
            Class::Varying => "varying",
            Class::Vertex => "vertex",
            Class::FaceVarying => "facevarying",
        }
    }
}

/// Type of a parameter.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Ty {
    Float,
    Integer,
    String,
    Color,
    Point,
    Vector,
    Normal,
    HPoint,
    Matrix,
}

impl Ty {
    fn from_name(s: &str) -> Option<Ty> {
        Some(match s {
            "float" => Ty::Float,
            "integer" | "int" => Ty::Integer,
            "string" => Ty::String,
            "color" => Ty::Color,
            "point" => Ty::Point,
            "vector" => Ty::Vector,
            "normal" => Ty::Normal,
            "hpoint" => Ty::HPoint,
            "matrix" => Ty::Matrix,
            _ => return None,
        })
    }

    pub fn name(self) -> &'static str {
        match self {
            Ty::Float => "float",
            Ty::Integer => "integer",
            Ty::String => "string",
            Ty::Color => "color",
            Ty::Point => "point",
            Ty::Vector => "vector",
            Ty::Normal => "normal",
            Ty::HPoint => "hpoint",
            Ty::Matrix => "matrix",
        }
    }

    /// Numbers (or strings) per value.
    pub fn width(self) -> usize {
        match self {
            Ty::Float | Ty::Integer | Ty::String => 1,
            Ty::Color | Ty::Point | Ty::Vector | Ty::Normal => 3,
            Ty::HPoint => 4,
            Ty::Matrix => 16,
        }
    }
}

/// A declaration: class, type and array length (`float[2]` has length 2).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Decl {
    pub class: Class,
    pub ty: Ty,
    pub len: usize,
}

impl Decl {
    pub const fn new(class: Class, ty: Ty, len: usize) -> Decl {
        Decl { class, ty, len }
    }

    /// Numbers one value of this declaration takes.
    pub fn width(&self) -> usize {
        self.ty.width() * self.len
    }

    /// Numbers a primitive with the given counts of uniform, varying, vertex and
    /// facevarying values needs.
    pub fn count(&self, sizes: Sizes) -> usize {
        let n = match self.class {
            Class::Constant => 1,
            Class::Uniform => sizes.uniform,
            Class::Varying => sizes.varying,
            Class::Vertex => sizes.vertex,
            Class::FaceVarying => sizes.facevarying,
        };
        n.saturating_mul(self.width())
    }

    /// Parses `"[class] type[[n]] [name]"` (the class defaults to uniform). Returns
    /// the declaration and the name, if the text has one.
    pub fn parse(text: &str) -> Result<(Decl, Option<String>), String> {
        let words: Vec<&str> = text.split_whitespace().collect();
        let mut i = 0;
        let class = match words.first().and_then(|w| Class::from_name(w)) {
            Some(c) => {
                i = 1;
                c
            }
            None => Class::Uniform,
        };
        let Some(tw) = words.get(i) else {
            return Err(format!("declaration \"{text}\" has no type"));
        };
        let (tname, len) = match tw.find('[') {
            Some(b) => {
                let inner = tw[b + 1..]
                    .strip_suffix(']')
                    .ok_or_else(|| format!("bad array type \"{tw}\" in \"{text}\""))?;
                let n: usize = inner
                    .parse()
                    .ok()
                    .filter(|&n| (1..=1 << 16).contains(&n))
                    .ok_or_else(|| format!("bad array length \"{inner}\" in \"{text}\""))?;
                (&tw[..b], n)
            }
            None => (*tw, 1),
        };
        let ty = Ty::from_name(tname).ok_or_else(|| {
            format!(
                "unknown type \"{tname}\" in \"{text}\" (expected float, integer, string, color, \
                 point, vector, normal, hpoint or matrix; classes constant, uniform, varying, \
                 vertex, facevarying)"
            )
        })?;
        let name = match &words[i + 1..] {
            [] => None,
            [n] => Some(n.to_string()),
            _ => return Err(format!("malformed declaration \"{text}\"")),
        };
        Ok((Decl { class, ty, len }, name))
    }
}

/// Values per class for one primitive.
#[derive(Clone, Copy, Debug, Default)]
pub struct Sizes {
    pub uniform: usize,
    pub varying: usize,
    pub vertex: usize,
    pub facevarying: usize,
}

/// The standard predeclared names (RI 3.2 Table 3.x and the standard shaders).
pub fn standard(name: &str) -> Option<Decl> {
    use Class::*;
    use Ty::*;
    Some(match name {
        "P" => Decl::new(Vertex, Point, 1),
        "Pw" => Decl::new(Vertex, HPoint, 1),
        "Pz" => Decl::new(Vertex, Float, 1),
        "N" => Decl::new(Varying, Normal, 1),
        "Np" => Decl::new(Uniform, Normal, 1),
        "Cs" | "Os" => Decl::new(Varying, Color, 1),
        "s" | "t" => Decl::new(Varying, Float, 1),
        "st" => Decl::new(Varying, Float, 2),
        "Ka" | "Kd" | "Ks" | "Kr" | "roughness" | "intensity" | "coneangle" | "conedeltaangle"
        | "beamdistribution" | "fov" | "distance" | "mindistance" | "maxdistance" | "Km"
        | "jitter" => Decl::new(Uniform, Float, 1),
        "specularcolor" | "lightcolor" | "background" => Decl::new(Uniform, Color, 1),
        "from" | "to" => Decl::new(Uniform, Point, 1),
        "texturename" | "shadowname" | "mapname" | "depthfilter" | "shader" | "texture"
        | "archive" | "procedural" | "display" | "resource" => Decl::new(Uniform, String, 1),
        "bucketsize" => Decl::new(Uniform, Integer, 2),
        "gridsize" | "eyesplits" | "binary" | "endofframe" | "sphere" => {
            Decl::new(Uniform, Float, 1)
        }
        "coordinatesystem" => Decl::new(Uniform, String, 1),
        _ => return None,
    })
}

/// A parameter value: numbers or strings.
#[derive(Clone, Debug, PartialEq)]
pub enum Values {
    Nums(Vec<f64>),
    Strs(Vec<String>),
}

impl Values {
    pub fn len(&self) -> usize {
        match self {
            Values::Nums(v) => v.len(),
            Values::Strs(v) => v.len(),
        }
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// One entry of a parameter list, as written.
#[derive(Clone, Debug)]
pub struct Param {
    /// The name without any inline declaration.
    pub name: String,
    /// An inline declaration (`"uniform float Ks"`), if the name carried one.
    pub inline: Option<Decl>,
    pub values: Values,
    /// Where the name and the value start.
    pub at: Pos,
    pub vat: Pos,
}

impl Param {
    pub fn nums(&self) -> Option<&[f64]> {
        match &self.values {
            Values::Nums(v) => Some(v),
            Values::Strs(_) => None,
        }
    }

    pub fn strs(&self) -> Option<&[String]> {
        match &self.values {
            Values::Strs(v) => Some(v),
            Values::Nums(_) => None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn declarations_parse() {
        let (d, n) = Decl::parse("uniform float Ks").unwrap();
        assert_eq!(d, Decl::new(Class::Uniform, Ty::Float, 1));
        assert_eq!(n.as_deref(), Some("Ks"));
        let (d, n) = Decl::parse("constant color Cs").unwrap();
        assert_eq!(d.class, Class::Constant);
        assert_eq!(d.ty, Ty::Color);
        assert_eq!(n.as_deref(), Some("Cs"));
        let (d, n) = Decl::parse("varying float[2]").unwrap();
        assert_eq!((d.len, d.width()), (2, 2));
        assert!(n.is_none());
        let (d, _) = Decl::parse("point").unwrap();
        assert_eq!(d.class, Class::Uniform);
        assert!(Decl::parse("varying flaot x")
            .unwrap_err()
            .contains("unknown type"));
        assert!(Decl::parse("vertex").unwrap_err().contains("no type"));
        assert!(Decl::parse("float[0] x").is_err());
        assert!(Decl::parse("float x y").is_err());
        let s = Sizes {
            uniform: 2,
            varying: 4,
            vertex: 16,
            facevarying: 8,
        };
        assert_eq!(standard("P").unwrap().count(s), 48);
        assert_eq!(standard("st").unwrap().count(s), 8);
        assert_eq!(Decl::parse("facevarying color").unwrap().0.count(s), 24);
    }
}
