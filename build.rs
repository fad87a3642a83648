//! Two outputs from `shaders/**/*.wgsl`:
//!
//! - `shader_sources.rs`: every file embedded into the binary, so the pipeline cache can look a
//!   kernel family up by name (`conv`, `include/activations`, ...) without a hand-kept list. The
//!   paths are written relative to `CARGO_MANIFEST_DIR`, resolved when the crate compiles:
//!   checkouts sharing one target directory share this script's output, and absolute paths would
//!   embed whichever checkout ran it last.
//! - `shader_types.rs`: the Rust side of the shader interface, generated with naga from the
//!   expanded sources (the same include rule as the runtime, `src/gpu/wgsl_include.rs`): one
//!   `#[repr(C)]` Pod struct per WGSL struct that a uniform or storage binding uses, with padding
//!   fields where naga's layout puts gaps, and one `Overrides` struct per file that declares
//!   `override` constants. A struct or override declared in an include comes out once, in the
//!   include's module; each family re-exports the structs it binds. The WGSL is the only place
//!   a struct is written.
//!
//! `layout_cases.rs` is the same generator run on `tests/shader_layout_cases.wgsl`, whose
//! expected layout `tests/shader_layout.rs` checks by hand.
//!
//! A shader naga rejects, or a struct that has no faithful Rust value type (a `vec3` array
//! element, a matrix of 3 rows, a runtime-sized array inside a struct, a `bool`), is a build
//! error naming it.
#[path = "src/gpu/wgsl_include.rs"]
mod wgsl_include;

use naga::proc::Layouter;
use naga::{AddressSpace, ArraySize, Handle, Module, ScalarKind, Type, TypeInner};
use std::collections::{BTreeMap, BTreeSet};
use std::fmt::Write as _;
use std::{env, fs, path::Path};

fn collect(dir: &Path, root: &Path, out: &mut Vec<String>) {
    let Ok(entries) = fs::read_dir(dir) else { return };
    let mut entries: Vec<_> = entries.flatten().collect();
    entries.sort_by_key(|e| e.path());
    for e in entries {
        let p = e.path();
        if p.is_dir() {
            collect(&p, root, out);
        } else if p.extension().is_some_and(|x| x == "wgsl") {
            let rel = p.strip_prefix(root).unwrap().with_extension("");
            out.push(rel.to_string_lossy().replace('\\', "/"));
        }
    }
}

/// What one WGSL file (`conv`, `include/quad_acc`) contributes to the generated module tree.
#[derive(Default)]
struct ModuleOut {
    /// Struct name -> its Rust definition.
    structs: BTreeMap<String, String>,
    /// Structs declared in an include that this family's bindings use: (include, name).
    reexports: BTreeSet<(String, String)>,
    /// The overrides declared in this file, in declaration order: (WGSL key, Rust field, type).
    overrides: Vec<(String, String, String)>,
    /// The families whose expanded source holds this file's overrides.
    override_families: BTreeSet<String>,
}

/// The generator: `types_path` is where the emitted module tree lives (for paths between
/// modules), `gpu_path` the crate's `gpu` module (for `StructLayout` and `ShaderOverrides`).
struct Gen {
    types_path: String,
    gpu_path: String,
    modules: BTreeMap<String, ModuleOut>,
    /// (file, struct) -> one `StructLayout` entry (`FAMILIES` left to fill in), the families
    /// that bind it.
    layouts: BTreeMap<(String, String), (String, BTreeSet<String>)>,
}

const RUST_KEYWORDS: &[&str] = &[
    "as", "break", "const", "continue", "crate", "else", "enum", "extern", "false", "fn", "for", "if", "impl", "in",
    "let", "loop", "match", "mod", "move", "mut", "pub", "ref", "return", "self", "static", "struct", "super", "trait",
    "true", "type", "unsafe", "use", "where", "while", "async", "await", "dyn", "abstract", "become", "box", "do",
    "final", "macro", "override", "priv", "typeof", "unsized", "virtual", "yield", "try", "gen",
];

fn ident(name: &str) -> String {
    let name = name.replace('-', "_");
    if RUST_KEYWORDS.contains(&name.as_str()) {
        format!("r#{name}")
    } else {
        name
    }
}

fn module_path(file: &str) -> String {
    file.split('/').map(ident).collect::<Vec<_>>().join("::")
}

impl Gen {
    fn new(types_path: &str, gpu_path: &str) -> Gen {
        Gen {
            types_path: types_path.into(),
            gpu_path: gpu_path.into(),
            modules: BTreeMap::new(),
            layouts: BTreeMap::new(),
        }
    }

    /// Parse `family` (expanded source `src`, `origins` from the expansion) and record its
    /// binding structs and overrides.
    fn family(&mut self, family: &str, src: &str, origins: &[(usize, String)]) {
        let module = naga::front::wgsl::parse_str(src)
            .unwrap_or_else(|e| panic!("shaders/{family}.wgsl: {}", e.emit_to_string(src)));
        let mut layouter = Layouter::default();
        layouter.update(module.to_ctx()).unwrap_or_else(|e| panic!("shaders/{family}.wgsl: layout: {e}"));
        let cx = Cx { module: &module, layouter: &layouter, origins, family };

        let mut structs = Vec::new();
        for (_, var) in module.global_variables.iter() {
            if matches!(var.space, AddressSpace::Uniform | AddressSpace::Storage { .. }) {
                // A storage binding may be a runtime-sized array of structs (`array<Desc>`).
                let ty = match module.types[var.ty].inner {
                    TypeInner::Array { base, size: ArraySize::Dynamic, .. } => base,
                    _ => var.ty,
                };
                reachable_structs(&module, ty, &mut structs);
            }
        }
        for ty in structs {
            let name = module.types[ty].name.clone().unwrap_or_else(|| panic!("{family}: a struct without a name"));
            let file = cx.origin(module.types.get_span(ty), &name);
            let code = self.struct_code(&cx, ty, &file, &name);
            let m = self.modules.entry(file.clone()).or_default();
            match m.structs.get(&name) {
                Some(prev) if *prev != code => {
                    panic!("struct {name} of shaders/{file}.wgsl lays out differently in shaders/{family}.wgsl")
                }
                Some(_) => {}
                None => {
                    m.structs.insert(name.clone(), code);
                }
            }
            if file != family {
                self.modules.entry(family.to_string()).or_default().reexports.insert((file.clone(), name.clone()));
            }
            let path = format!("{}::{}::{}", self.types_path, module_path(&file), ident(&name));
            let entry = self.layouts.entry((file.clone(), name.clone()));
            let (_, families) = entry
                .or_insert_with(|| (layout_entry(&module, ty, &file, &name, &path, &self.gpu_path), BTreeSet::new()));
            families.insert(family.to_string());
        }

        for (h, o) in module.overrides.iter() {
            let name = o.name.clone().unwrap_or_else(|| panic!("{family}: an override without a name"));
            let file = cx.origin(module.overrides.get_span(h), &name);
            let key = o.id.map_or(name.clone(), |id| id.to_string());
            let ty = match module.types[o.ty].inner {
                TypeInner::Scalar(s) => scalar_ty(s, family, &name).to_string(),
                _ => panic!("{family}: override {name} is not a scalar"),
            };
            let m = self.modules.entry(file).or_default();
            if !m.overrides.iter().any(|(k, _, _)| *k == key) {
                m.overrides.push((key, ident(&name.to_lowercase()), ty));
            }
            m.override_families.insert(family.to_string());
        }
    }

    fn struct_code(&self, cx: &Cx, ty: Handle<Type>, file: &str, name: &str) -> String {
        let (module, family) = (cx.module, cx.family);
        let TypeInner::Struct { ref members, span } = module.types[ty].inner else { unreachable!() };
        let mut fields = String::new();
        let mut asserts = String::new();
        let rname = ident(name);
        let mut at = 0u32;
        for m in members {
            let mname = m.name.clone().unwrap_or_else(|| panic!("{family}: struct {name} has a member without a name"));
            let what = format!("shaders/{file}.wgsl: {name}.{mname}");
            let (rty, size) = self.rust_ty(cx, m.ty, &what);
            if m.offset > at {
                let _ = writeln!(fields, "    pub {}: {},", pad_name(at), pad_ty(at, m.offset - at));
            }
            let f = ident(&mname);
            let _ = writeln!(fields, "    pub {f}: {rty},");
            let _ = writeln!(asserts, "const _: () = assert!(core::mem::offset_of!({rname}, {f}) == {});", m.offset);
            at = m.offset + size;
        }
        if span > at {
            let _ = writeln!(fields, "    pub {}: {},", pad_name(at), pad_ty(at, span - at));
        }
        let _ = writeln!(asserts, "const _: () = assert!(core::mem::size_of::<{rname}>() == {span});");
        format!(
            "/// `struct {name}` of `shaders/{file}.wgsl` ({span} bytes).\n\
             #[repr(C)]\n\
             #[derive(Clone, Copy, Debug, bytemuck::Pod, bytemuck::Zeroable)]\n\
             pub struct {rname} {{\n{fields}}}\n\n\
             impl Default for {rname} {{\n    fn default() -> Self {{\n        bytemuck::Zeroable::zeroed()\n    }}\n}}\n\n\
             {asserts}"
        )
    }

    /// The Rust type of a WGSL type and its size, which must be naga's size of it: a type whose
    /// Rust value would lay out differently (an array stride above the element's size) is an error.
    fn rust_ty(&self, cx: &Cx, ty: Handle<Type>, what: &str) -> (String, u32) {
        let module = cx.module;
        let (rty, size) = match module.types[ty].inner {
            TypeInner::Scalar(s) | TypeInner::Atomic(s) => (scalar_ty(s, what, "").to_string(), s.width as u32),
            TypeInner::Vector { size, scalar } => {
                (format!("[{}; {}]", scalar_ty(scalar, what, ""), size as u32), size as u32 * scalar.width as u32)
            }
            TypeInner::Matrix { columns, rows, scalar } => {
                let (c, r) = (columns as u32, rows as u32);
                (format!("[[{}; {r}]; {c}]", scalar_ty(scalar, what, "")), c * r * scalar.width as u32)
            }
            TypeInner::Array { base, size: ArraySize::Constant(n), stride } => {
                let (elem, elem_size) = self.rust_ty(cx, base, what);
                if elem_size != stride {
                    panic!("{what}: array stride {stride} is not its element's size {elem_size}; use a 16-byte element (vec4) so Rust can mirror it");
                }
                (format!("[{elem}; {n}]"), n.get() * stride)
            }
            TypeInner::Array { .. } => panic!("{what}: an array whose size is not a constant has no Rust value type"),
            TypeInner::Struct { span, .. } => {
                let n = module.types[ty].name.as_deref().expect("structs are named");
                let file = cx.origin(module.types.get_span(ty), n);
                (format!("{}::{}::{}", self.types_path, module_path(&file), ident(n)), span)
            }
            ref other => panic!("{what}: {other:?} is not host-shareable"),
        };
        if cx.layouter[ty].size != size {
            panic!("{what}: naga lays it out in {} bytes, a Rust {rty} takes {size}", cx.layouter[ty].size);
        }
        (rty, size)
    }

    /// The whole generated module tree.
    fn emit(&self) -> String {
        let mut tree = Tree::default();
        for (file, m) in &self.modules {
            let mut body = String::new();
            for (inc, name) in &m.reexports {
                let _ = writeln!(body, "pub use {}::{}::{};", self.types_path, module_path(inc), ident(name));
            }
            for code in m.structs.values() {
                body.push('\n');
                body.push_str(code);
            }
            if !m.overrides.is_empty() {
                body.push_str(&self.overrides_code(file, m));
            }
            let mut node = &mut tree;
            for seg in file.split('/') {
                node = node.children.entry(ident(seg)).or_default();
            }
            node.body = body;
        }
        let mut out = String::new();
        tree.write(&mut out, self.modules.keys().cloned().collect(), "");
        let _ = writeln!(out, "\n/// The layout of every generated struct, for the test against naga.");
        let _ = writeln!(out, "pub static LAYOUTS: &[{}::StructLayout] = &[", self.gpu_path);
        for (entry, families) in self.layouts.values() {
            let families: Vec<String> = families.iter().map(|f| format!("{f:?}")).collect();
            out.push_str(&entry.replace("FAMILIES", &families.join(", ")));
        }
        out.push_str("];\n");
        out
    }

    fn overrides_code(&self, file: &str, m: &ModuleOut) -> String {
        let mut fields = String::new();
        let mut pushes = String::new();
        for (key, field, ty) in &m.overrides {
            let _ = writeln!(fields, "    /// `{key}`.\n    pub {field}: Option<{ty}>,");
            let _ = writeln!(
                pushes,
                "        if let Some(v) = self.{field} {{\n            c.push(({key:?}, f64::from(v)));\n        }}"
            );
        }
        let families: Vec<String> = m.override_families.iter().map(|f| format!("{f:?}")).collect();
        format!(
            "\n/// The `override` constants declared in `shaders/{file}.wgsl`; `None` keeps the WGSL default.\n\
             #[derive(Clone, Copy, Debug, Default, PartialEq)]\n\
             pub struct Overrides {{\n{fields}}}\n\n\
             impl {gpu}::ShaderOverrides for Overrides {{\n\
             \x20   const FAMILIES: &'static [&'static str] = &[{fam}];\n\n\
             \x20   fn constants(&self) -> Vec<(&'static str, f64)> {{\n\
             \x20       let mut c = Vec::new();\n{pushes}        c\n    }}\n}}\n",
            gpu = self.gpu_path,
            fam = families.join(", "),
        )
    }
}

/// One parsed family: its module, naga's layout of it and where each part of its expanded
/// source came from.
struct Cx<'a> {
    module: &'a Module,
    layouter: &'a Layouter,
    origins: &'a [(usize, String)],
    family: &'a str,
}

impl Cx<'_> {
    /// The file that declares the item at `span`.
    fn origin(&self, span: naga::Span, what: &str) -> String {
        let start = span.to_range().map(|r| r.start).unwrap_or_else(|| panic!("{}: {what} has no span", self.family));
        origin_of(self.origins, start).unwrap_or(self.family).to_string()
    }
}

/// The file that wrote byte `pos` of an expansion, from its `origins`.
pub fn origin_of(origins: &[(usize, String)], pos: usize) -> Option<&str> {
    origins.iter().rev().find(|(start, _)| *start <= pos).map(|(_, f)| f.as_str())
}

#[derive(Default)]
struct Tree {
    body: String,
    children: BTreeMap<String, Tree>,
}

impl Tree {
    fn write(&self, out: &mut String, files: BTreeSet<String>, prefix: &str) {
        out.push_str(&self.body);
        for (name, child) in &self.children {
            let path = if prefix.is_empty() { name.clone() } else { format!("{prefix}/{name}") };
            let doc = if files.contains(&path) {
                format!("/// Generated from `shaders/{path}.wgsl`.")
            } else {
                format!("/// Generated from `shaders/{path}/`.")
            };
            let _ = writeln!(out, "\n{doc}\npub mod {name} {{");
            child.write(out, files.clone(), &path);
            out.push_str("}\n");
        }
    }
}

fn reachable_structs(module: &Module, ty: Handle<Type>, out: &mut Vec<Handle<Type>>) {
    match module.types[ty].inner {
        TypeInner::Struct { ref members, .. } => {
            // Members first: a struct's code names its members' types.
            for m in members {
                reachable_structs(module, m.ty, out);
            }
            if !out.contains(&ty) {
                out.push(ty);
            }
        }
        TypeInner::Array { base, .. } => reachable_structs(module, base, out),
        _ => {}
    }
}

fn scalar_ty(s: naga::Scalar, what: &str, name: &str) -> &'static str {
    match (s.kind, s.width) {
        (ScalarKind::Uint, 4) => "u32",
        (ScalarKind::Sint, 4) => "i32",
        (ScalarKind::Float, 4) => "f32",
        (ScalarKind::Uint, 8) => "u64",
        (ScalarKind::Sint, 8) => "i64",
        (ScalarKind::Float, 8) => "f64",
        (ScalarKind::Float, 2) => "half::f16",
        (ScalarKind::Bool, _) if !name.is_empty() => "bool", // overrides only: not host-shareable
        _ => panic!("{what} {name}: scalar {s:?} has no Rust mirror"),
    }
}

fn pad_name(at: u32) -> String {
    format!("_pad_at_{at}")
}

fn pad_ty(at: u32, bytes: u32) -> String {
    if at.is_multiple_of(4) && bytes.is_multiple_of(4) {
        format!("[u32; {}]", bytes / 4)
    } else {
        format!("[u8; {bytes}]")
    }
}

fn layout_entry(module: &Module, ty: Handle<Type>, file: &str, name: &str, path: &str, gpu: &str) -> String {
    let TypeInner::Struct { ref members, .. } = module.types[ty].inner else { unreachable!() };
    let mut fields = String::new();
    for m in members {
        let n = m.name.as_deref().unwrap_or_default();
        let f = ident(n);
        let _ = writeln!(
            fields,
            "            {gpu}::FieldLayout {{ name: {n:?}, offset: core::mem::offset_of!({path}, {f}), size: size_of_field(|s: &{path}| &s.{f}) }},"
        );
    }
    format!(
        "    {gpu}::StructLayout {{\n        file: {file:?},\n        families: &[FAMILIES],\n        name: {name:?},\n        size: core::mem::size_of::<{path}>(),\n        fields: &[\n{fields}        ],\n    }},\n"
    )
}

/// Parse and generate every file named in `families`, expanded over the raw `texts`.
fn generate(gen: &mut Gen, families: &[String], texts: &BTreeMap<String, String>) {
    let lookup = |n: &str| texts.get(n).map(String::as_str);
    for family in families {
        let mut src = String::new();
        let mut origins = Vec::new();
        wgsl_include::expand(family, &[], &lookup, &mut src, &mut Vec::new(), &mut origins)
            .unwrap_or_else(|e| panic!("shaders/{family}.wgsl: {e}"));
        gen.family(family, &src, &origins);
    }
}

const SIZE_OF_FIELD: &str = "\n/// The size of the field `f` picks, for the layout table.\nconst fn size_of_field<S, T>(_: fn(&S) -> &T) -> usize {\n    core::mem::size_of::<T>()\n}\n";

fn main() {
    let root = Path::new("shaders");
    println!("cargo:rerun-if-changed=shaders");
    println!("cargo:rerun-if-changed=src/gpu/wgsl_include.rs");
    println!("cargo:rerun-if-changed=tests/shader_layout_cases.wgsl");
    let mut files = Vec::new();
    collect(root, root, &mut files);
    let mut src = String::from(
        "/// (name, source) of every WGSL file under `shaders/`.\npub static SHADER_SOURCES: &[(&str, &str)] = &[\n",
    );
    for name in &files {
        let file = format!("/shaders/{name}.wgsl");
        src.push_str(&format!("    ({name:?}, include_str!(concat!(env!(\"CARGO_MANIFEST_DIR\"), {file:?}))),\n"));
    }
    src.push_str("];\n");
    let out_dir = env::var("OUT_DIR").unwrap();
    let out = Path::new(&out_dir);
    fs::write(out.join("shader_sources.rs"), src).unwrap();

    // Includes are fragments: they are generated as part of the families that include them.
    let families: Vec<String> = files.iter().filter(|f| !f.starts_with("include/")).cloned().collect();
    let mut gen = Gen::new("crate::gpu::shader_types", "crate::gpu");
    let texts: BTreeMap<String, String> =
        files.iter().map(|f| (f.clone(), fs::read_to_string(root.join(format!("{f}.wgsl"))).unwrap())).collect();
    generate(&mut gen, &families, &texts);
    fs::write(out.join("shader_types.rs"), gen.emit() + SIZE_OF_FIELD).unwrap();

    let mut cases = Gen::new("crate::cases", "tapvision::gpu");
    let case = "shader_layout_cases".to_string();
    let texts = BTreeMap::from([(case.clone(), fs::read_to_string("tests/shader_layout_cases.wgsl").unwrap())]);
    generate(&mut cases, &[case], &texts);
    fs::write(out.join("layout_cases.rs"), cases.emit() + SIZE_OF_FIELD).unwrap();
}
