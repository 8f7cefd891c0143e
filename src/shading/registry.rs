//! Node types registered from Rust: the extension point of the shade-tree system.
//!
//! A library user implements [`NodeKernel`] — a name, typed inputs with defaults, an
//! output type and a function over a whole batch in structure-of-arrays form — and
//! registers it in a [`NodeRegistry`] passed to
//! [`crate::scene::Scene::load_with`]. Scene files and shader graphs then use it
//! like any built-in node (`type = "my_node"`); the compiler type-checks its inputs,
//! folds it when every input is constant (if it is [`NodeKernel::pure`]) and merges
//! repeated uses. See `docs/library.md`.

use std::collections::BTreeMap;
use std::fmt;
use std::sync::Arc;

use super::eval::Arg;
use super::types::{ShaderType, Value};

/// One input of a node type.
#[derive(Clone, Debug)]
pub struct PortSpec {
    pub name: String,
    pub ty: ShaderType,
    /// Used when the graph leaves the input unconnected; `None` makes it required.
    pub default: Option<Value>,
}

impl PortSpec {
    pub fn new(name: &str, ty: ShaderType, default: Option<Value>) -> PortSpec {
        PortSpec {
            name: name.to_string(),
            ty,
            default,
        }
    }
}

/// A node type implemented in Rust, evaluated over a batch.
///
/// `eval` receives one [`Arg`] per input (in [`NodeKernel::inputs`] order; string
/// inputs are not passed — they are compile-time constants, see
/// [`NodeKernel::configure`]) and writes `out`: one slice per output lane (1 for a
/// float, 3 for a triple), each as long as the batch chunk. It is called once per
/// chunk of at most [`super::eval::CHUNK`] points, never per point, and must not
/// allocate in the common case.
pub trait NodeKernel: Send + Sync {
    /// The type name used in scene files.
    fn name(&self) -> &str;
    fn inputs(&self) -> Vec<PortSpec>;
    fn output(&self) -> ShaderType;
    /// Whether the output depends on the inputs only (then the compiler may fold and
    /// merge it). Default true.
    fn pure(&self) -> bool {
        true
    }
    /// Called at compile time with the values of the node's string inputs (in input
    /// order); may reject them with a message (reported at the node's line). The
    /// kernel used for the node is the one returned. Default: accept, unchanged.
    fn configure(&self, _strings: &[&str]) -> Result<Option<Arc<dyn NodeKernel>>, String> {
        Ok(None)
    }
    fn eval(&self, args: &[Arg<'_>], out: &mut [&mut [f32]]);
}

impl fmt::Debug for dyn NodeKernel {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "NodeKernel({})", self.name())
    }
}

/// The node types available to graphs beyond the built-ins.
#[derive(Clone, Default)]
pub struct NodeRegistry {
    custom: BTreeMap<String, Arc<dyn NodeKernel>>,
}

impl NodeRegistry {
    pub fn new() -> NodeRegistry {
        NodeRegistry::default()
    }

    /// Registers `kernel` under its name. A name already taken by a built-in node
    /// or an earlier registration is an error (returned as its message).
    pub fn register(&mut self, kernel: Arc<dyn NodeKernel>) -> Result<(), String> {
        let name = kernel.name().to_string();
        if super::nodes::is_builtin(&name) {
            return Err(format!("node type \"{name}\" is a built-in"));
        }
        if self.custom.contains_key(&name) {
            return Err(format!("node type \"{name}\" is already registered"));
        }
        if kernel.output() == ShaderType::String {
            return Err(format!("node type \"{name}\": outputs cannot be strings"));
        }
        self.custom.insert(name, kernel);
        Ok(())
    }

    pub fn get(&self, name: &str) -> Option<&Arc<dyn NodeKernel>> {
        self.custom.get(name)
    }

    pub fn names(&self) -> impl Iterator<Item = &str> {
        self.custom.keys().map(String::as_str)
    }
}

impl fmt::Debug for NodeRegistry {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_list().entries(self.custom.keys()).finish()
    }
}
