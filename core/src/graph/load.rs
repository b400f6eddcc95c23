//! From a file on disk to one flat graph: variant chains, command-line overrides, variables.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

use super::file::{self, GraphDef, GraphFile, Location, Sources, VariantDef};
use super::{GraphError, Problem};

/// How deep a chain of variants may go.
pub const MAX_VARIANT_DEPTH: usize = 64;

/// The largest graph file read (graphs are written by hand; this keeps `base: "/dev/zero"`
/// from filling memory).
pub const MAX_GRAPH_BYTES: u64 = 16 << 20;

/// Read a graph file, at most [`MAX_GRAPH_BYTES`].
pub fn read_graph_text(path: &Path) -> std::io::Result<String> {
    crate::fsutil::read_to_string_bounded(path, MAX_GRAPH_BYTES).map_err(|e| {
        if e.kind() == std::io::ErrorKind::OutOfMemory {
            std::io::Error::new(
                std::io::ErrorKind::InvalidData,
                format!(
                    "larger than {}, the most a graph file may hold (graphs are hand-written text)",
                    crate::budget::human(MAX_GRAPH_BYTES as u128)
                ),
            )
        } else {
            e
        }
    })
}

/// A flat graph plus what is needed to point at its source text in errors.
#[derive(Debug, Clone)]
pub struct LoadedGraph {
    pub def: GraphDef,
    /// The file that was loaded (the top of the variant chain).
    pub path: PathBuf,
    /// Every file read, with its text, top first.
    pub sources: Vec<(PathBuf, String)>,
    /// For nodes a variant changed (`replace`, `set`, `rewire`): where the top-most change
    /// is, so that a problem with the node points at the variant's line, not the base's.
    /// Also `node.param` keys a variant's `set` changed: where the top-most change is.
    pub changed_at: BTreeMap<String, Location>,
    /// `node.param` keys the command line (`--set`) changed: no file line is theirs.
    pub set_by_args: BTreeSet<String>,
}

/// Changes from the command line, applied after variants.
#[derive(Debug, Clone, Default)]
pub struct Overrides {
    /// `node.param` → value.
    pub set: Vec<(String, serde_json::Value)>,
    /// Variables (`--input` sets `input`, `--out` sets `out`).
    pub vars: BTreeMap<String, String>,
}

/// Split a command-line assignment `KEY=VALUE` at its first `=`; `shape` is what the
/// message says was expected (`NODE.PARAM=VALUE`, `NAME=VALUE`, ...).
pub fn split_assignment<'a>(arg: &'a str, shape: &str) -> Result<(&'a str, &'a str), String> {
    arg.split_once('=')
        .ok_or_else(|| format!("`{arg}`: expected {shape}"))
}

/// `KEY=VALUE` arguments as a parameter map, values in RON (bare words are strings): a
/// stage's parameters for `apply`, a synthetic scene's for `synth --set`. `flag` prefixes
/// the message (`--set`; empty for positional arguments).
pub fn parse_params(
    args: &[String],
    shape: &str,
    flag: &str,
) -> Result<serde_json::Map<String, serde_json::Value>, String> {
    let mut map = serde_json::Map::new();
    for a in args {
        let flagged = |m: String| {
            if flag.is_empty() {
                m
            } else {
                format!("{flag} {m}")
            }
        };
        let (k, v) = split_assignment(a, shape).map_err(flagged)?;
        map.insert(k.to_string(), file::parse_value(v));
    }
    Ok(map)
}

impl Overrides {
    /// `--set NODE.PARAM=VALUE` and `--var NAME=VALUE` arguments; messages name the flag.
    pub fn from_args(set: &[String], vars: &[String]) -> Result<Self, String> {
        let mut o = Self::default();
        for s in set {
            o.set
                .push(Self::parse_set(s).map_err(|e| format!("--set {e}"))?);
        }
        for v in vars {
            let (k, val) = split_assignment(v, "NAME=VALUE").map_err(|e| format!("--var {e}"))?;
            o.vars.insert(k.to_string(), val.to_string());
        }
        Ok(o)
    }

    /// Parse `node.param=value` (value in RON; bare words are strings).
    pub fn parse_set(arg: &str) -> Result<(String, serde_json::Value), String> {
        let (k, v) = split_assignment(arg, "NODE.PARAM=VALUE")?;
        if !k.contains('.') {
            return Err(format!(
                "`{arg}`: expected NODE.PARAM=VALUE (no `.` in `{k}`)"
            ));
        }
        let value = file::try_parse_value(v).map_err(|e| format!("`{arg}`: {e}"))?;
        Ok((k.trim().to_string(), value))
    }
}

impl LoadedGraph {
    /// Read `path`, following `base:` links of variants.
    pub fn load(path: &Path) -> Result<Self, GraphError> {
        let text = read_graph_text(path).map_err(|source| GraphError::Read {
            path: path.to_path_buf(),
            source,
        })?;
        Self::from_text(&text, path)
    }

    /// Parse `text` as if read from `path` (bases resolve relative to `path`'s folder).
    pub fn from_text(text: &str, path: &Path) -> Result<Self, GraphError> {
        Self::from_text_with(text, path, &read_graph_text)
    }

    /// As [`Self::from_text`], reading base graphs through `read` (e.g. graphs embedded in
    /// the binary, for `seamflow demo`).
    pub fn from_text_with(
        text: &str,
        path: &Path,
        read: &dyn Fn(&Path) -> std::io::Result<String>,
    ) -> Result<Self, GraphError> {
        let mut sources = Vec::new();
        let mut changed_at = BTreeMap::new();
        let def = resolve(text, path, &mut sources, &mut changed_at, 0, read)?;
        Ok(Self {
            def,
            path: path.to_path_buf(),
            sources,
            changed_at,
            set_by_args: BTreeSet::new(),
        })
    }

    /// Where `needle` (e.g. `"voxel"`) first appears in the loaded files, top file first.
    pub fn locate(&self, needle: &str) -> Option<Location> {
        self.sources.iter().find_map(|(file, text)| {
            file::locate(text, needle, 0).map(|(line, col)| Location {
                file: file.clone(),
                line,
                col,
            })
        })
    }

    /// The location of node `id`'s definition (or of the variant line that last changed it).
    pub fn node_location(&self, id: &str) -> Option<Location> {
        if let Some(l) = self.changed_at.get(id) {
            return Some(l.clone());
        }
        self.locate(&format!("id: \"{id}\""))
            .or_else(|| self.locate(&format!("\"{id}\"")))
    }

    /// Where parameter `param` of node `id` is given: the variant `set` that last changed it,
    /// else the parameter's own `param:` in the node's text (the RON parser keeps no
    /// positions of values it accepted, so the node's text is searched), else the node.
    /// `None` for a parameter the command line set.
    pub fn param_location(&self, id: &str, param: &str) -> Option<Location> {
        let key = format!("{id}.{param}");
        if self.set_by_args.contains(&key) {
            return None;
        }
        if let Some(l) = self.changed_at.get(&key) {
            return Some(l.clone());
        }
        // in the text of the node where it was last changed (a `replace`), else where it is defined
        let search = |at: &Location| -> Option<Location> {
            let (_, text) = self.sources.iter().find(|(f, _)| *f == at.file)?;
            let start = file::offset_of(text, at.line, at.col)?;
            let end = text[start + 1..]
                .find("Node(")
                .map_or(text.len(), |i| start + 1 + i);
            let from = file::find_field(&text[start..end], param)? + start;
            let (line, col) = file::locate(text, param, from)?;
            Some(Location {
                file: at.file.clone(),
                line,
                col,
            })
        };
        let node = self.node_location(id)?;
        search(&node)
            .or_else(|| {
                self.locate(&format!("id: \"{id}\""))
                    .and_then(|defined| search(&defined))
            })
            .or(Some(node))
    }

    /// Apply command-line `--set` overrides and substitute `$variables` (defaults from the
    /// graph's `vars`, overridden by `vars`). Every problem is reported.
    pub fn apply(&mut self, o: &Overrides) -> Result<(), GraphError> {
        let mut problems = Vec::new();
        for (key, value) in &o.set {
            self.set_by_args.insert(key.clone());
            if let Err(msg) = set_param(&mut self.def, key, value.clone()) {
                problems.push(Problem {
                    loc: None,
                    node: None,
                    msg: format!("--set {key}: {msg}"),
                });
            }
        }
        let mut raw = self.def.vars.clone();
        raw.extend(o.vars.clone());
        let vars = match resolve_vars(&raw) {
            Ok(v) => v,
            Err(msg) => {
                problems.push(Problem {
                    loc: self.locate("vars"),
                    node: None,
                    msg,
                });
                raw
            }
        };
        // (problem, node, parameter) of each substitution that failed
        let mut at_param: Vec<(usize, String, String)> = Vec::new();
        for node in &mut self.def.nodes {
            for (pname, v) in node.stage.params.iter_mut() {
                if let Err(msg) = substitute(v, &vars) {
                    at_param.push((problems.len(), node.id.clone(), pname.clone()));
                    problems.push(Problem {
                        loc: None,
                        node: Some(node.id.clone()),
                        msg: format!("parameter `{pname}`: {msg}"),
                    });
                }
            }
        }
        for (i, id, pname) in at_param {
            problems[i].loc = self.param_location(&id, &pname);
        }
        for p in &mut problems {
            if p.loc.is_none()
                && let Some(n) = &p.node
            {
                p.loc = self.node_location(n);
            }
        }
        self.def.vars = vars;
        if problems.is_empty() {
            Ok(())
        } else {
            Err(GraphError::Invalid(problems))
        }
    }
}

fn resolve(
    text: &str,
    path: &Path,
    sources: &mut Vec<(PathBuf, String)>,
    changed_at: &mut BTreeMap<String, Location>,
    depth: usize,
    read: &dyn Fn(&Path) -> std::io::Result<String>,
) -> Result<GraphDef, GraphError> {
    let looped = sources.iter().any(|(p, _)| same_file(p, path));
    if looped || depth >= MAX_VARIANT_DEPTH {
        let chain: Vec<String> = sources
            .iter()
            .map(|(p, _)| p.display().to_string())
            .collect();
        let msg = if looped {
            format!(
                "variant chain loops: {} -> {}",
                chain.join(" -> "),
                path.display()
            )
        } else {
            format!(
                "variant chain is deeper than {MAX_VARIANT_DEPTH} files: {} -> ... -> {} -> {}",
                chain[0],
                chain[chain.len() - 1],
                path.display()
            )
        };
        return Err(GraphError::Invalid(vec![Problem {
            loc: None,
            node: None,
            msg,
        }]));
    }
    sources.push((path.to_path_buf(), text.to_string()));
    let dir = path.parent().map(Path::to_path_buf).unwrap_or_default();
    match file::parse(text, path)? {
        GraphFile::Graph(mut g) => {
            absolutise_plugins(&mut g.plugins, &dir);
            Ok(g)
        }
        GraphFile::Variant(v) => {
            let base_path = dir.join(&v.base);
            let base_text = read(&base_path).map_err(|source| {
                let loc = file::locate(text, &format!("\"{}\"", v.base), 0);
                match loc {
                    Some((line, col)) => GraphError::Invalid(vec![Problem {
                        loc: Some(Location {
                            file: path.to_path_buf(),
                            line,
                            col,
                        }),
                        node: None,
                        msg: format!("cannot read base graph {}: {source}", base_path.display()),
                    }]),
                    None => GraphError::Read {
                        path: base_path.clone(),
                        source,
                    },
                }
            })?;
            let base = resolve(&base_text, &base_path, sources, changed_at, depth + 1, read)?;
            apply_variant(base, v, text, path, &dir, changed_at)
        }
    }
}

fn same_file(a: &Path, b: &Path) -> bool {
    match (a.canonicalize(), b.canonicalize()) {
        (Ok(x), Ok(y)) => x == y,
        _ => a == b,
    }
}

fn absolutise_plugins(plugins: &mut [String], dir: &Path) {
    for p in plugins {
        let path = Path::new(p.as_str());
        if path.is_relative() {
            *p = dir.join(path).display().to_string();
        }
    }
}

fn apply_variant(
    mut g: GraphDef,
    mut v: VariantDef,
    text: &str,
    path: &Path,
    dir: &Path,
    changed_at: &mut BTreeMap<String, Location>,
) -> Result<GraphDef, GraphError> {
    let mut problems = Vec::new();
    let at = |needle: &str| {
        file::locate(text, &format!("\"{needle}\""), 0).map(|(line, col)| Location {
            file: path.to_path_buf(),
            line,
            col,
        })
    };
    let known = |g: &GraphDef| g.nodes.iter().map(|n| n.id.clone()).collect::<Vec<_>>();
    let mut missing = |key: &str, id: &str, what: &str, g: &GraphDef| {
        let ids = known(g);
        let sugg = crate::registry::nearest(id, ids.iter().map(String::as_str));
        let hint = if sugg.is_empty() {
            String::new()
        } else {
            format!(" (did you mean `{}`?)", sugg[0])
        };
        problems.push(Problem {
            loc: at(key),
            node: None,
            msg: format!("{what}: the base graph has no node `{id}`{hint}"),
        });
    };
    // a node removed or replaced loses what deeper variants set on its parameters
    let forget = |changed_at: &mut BTreeMap<String, Location>, id: &str| {
        let prefix = format!("{id}.");
        changed_at.retain(|k, _| k != id && !k.starts_with(&prefix));
    };
    for id in &v.remove {
        let before = g.nodes.len();
        g.nodes.retain(|n| &n.id != id);
        forget(changed_at, id);
        if g.nodes.len() == before {
            missing(id, id, "remove", &g);
        }
    }
    let changed = changed_at;
    let changed_node = |changed: &mut BTreeMap<String, Location>, id: &str, key: &str| {
        if let Some(l) = at(key) {
            changed.insert(id.to_string(), l);
        }
    };
    for (id, stage) in std::mem::take(&mut v.replace) {
        match g.nodes.iter_mut().find(|n| n.id == id) {
            Some(n) => {
                n.stage = stage;
                forget(changed, &id);
                changed_node(changed, &id, &id);
            }
            None => missing(&id, &id, "replace", &g),
        }
    }
    for node in std::mem::take(&mut v.add) {
        if g.nodes.iter().any(|n| n.id == node.id) {
            problems.push(Problem {
                loc: at(&node.id),
                node: Some(node.id.clone()),
                msg: "add: a node with this id already exists (use `replace` to change its stage)"
                    .into(),
            });
        } else {
            g.nodes.push(node);
        }
    }
    for (key, value) in std::mem::take(&mut v.set) {
        if let Some((id, _)) = key.split_once('.') {
            changed_node(changed, id, &key);
            if let Some(l) = at(&key) {
                changed.insert(key.clone(), l);
            }
        }
        if let Err(msg) = set_param(&mut g, &key, value.0) {
            problems.push(Problem {
                loc: at(&key),
                node: None,
                msg: format!("set `{key}`: {msg}"),
            });
        }
    }
    for (key, sources) in std::mem::take(&mut v.rewire) {
        if let Some((id, _)) = key.split_once('.') {
            changed_node(changed, id, &key);
        }
        if let Err(msg) = rewire(&mut g, &key, sources) {
            problems.push(Problem {
                loc: at(&key),
                node: None,
                msg: format!("rewire `{key}`: {msg}"),
            });
        }
    }
    if let Some(n) = v.name {
        g.name = n;
    }
    if let Some(d) = v.doc {
        g.doc = d;
    }
    absolutise_plugins(&mut v.plugins, dir);
    g.plugins.extend(v.plugins);
    g.vars.extend(v.vars);
    if problems.is_empty() {
        Ok(g)
    } else {
        Err(GraphError::Invalid(problems))
    }
}

/// `node.param` = value; `node.param.sub[.sub…]` sets inside a nested parameter table (a
/// stage that runs other stages nests their parameters: `fit.plates.seam=1` for
/// `JointFit(plates: (seam: 1))`), making the tables that are not there yet.
pub fn set_param(g: &mut GraphDef, key: &str, value: serde_json::Value) -> Result<(), String> {
    let (id, param) = key
        .split_once('.')
        .ok_or_else(|| "expected `node.param`".to_string())?;
    let ids: Vec<String> = g.nodes.iter().map(|n| n.id.clone()).collect();
    let node = g.nodes.iter_mut().find(|n| n.id == id).ok_or_else(|| {
        let s = crate::registry::nearest(id, ids.iter().map(String::as_str));
        match s.first() {
            Some(s) => format!("no node `{id}` (did you mean `{s}`?)"),
            None => format!("no node `{id}`"),
        }
    })?;
    let mut path = param.split('.');
    let first = path.next().unwrap_or_default();
    let rest: Vec<&str> = path.collect();
    if first.is_empty() || rest.iter().any(|k| k.is_empty()) {
        return Err(format!(
            "expected `node.param` or `node.param.sub`, got `{key}`"
        ));
    }
    let Some((last, tables)) = rest.split_last() else {
        node.stage.params.insert(first.to_string(), value);
        return Ok(());
    };
    let mut at = node
        .stage
        .params
        .entry(first.to_string())
        .or_insert_with(|| serde_json::Value::Object(Default::default()));
    let mut name = first.to_string();
    for k in tables {
        at = table(at, &name)?
            .entry(k.to_string())
            .or_insert_with(|| serde_json::Value::Object(Default::default()));
        name = format!("{name}.{k}");
    }
    table(at, &name)?.insert(last.to_string(), value);
    Ok(())
}

/// `v` as a table of parameters, or an error naming it (`name`).
fn table<'a>(
    v: &'a mut serde_json::Value,
    name: &str,
) -> Result<&'a mut serde_json::Map<String, serde_json::Value>, String> {
    match v {
        serde_json::Value::Object(m) => Ok(m),
        other => Err(format!(
            "`{name}` is {other}, not a table of parameters: `{name}.…` cannot be set inside it"
        )),
    }
}

fn rewire(g: &mut GraphDef, key: &str, sources: Sources) -> Result<(), String> {
    let (id, port) = key
        .split_once('.')
        .ok_or_else(|| "expected `node.port`".to_string())?;
    let node = g
        .nodes
        .iter_mut()
        .find(|n| n.id == id)
        .ok_or_else(|| format!("no node `{id}`"))?;
    node.inputs.insert(port.to_string(), sources);
    Ok(())
}

/// Replace `$name` / `${name}` in every string inside `v`; `$$` is a literal `$`.
fn substitute(v: &mut serde_json::Value, vars: &BTreeMap<String, String>) -> Result<(), String> {
    match v {
        serde_json::Value::String(s) if s.contains('$') => {
            *s = expand(s, vars)?;
            Ok(())
        }
        serde_json::Value::Array(a) => a.iter_mut().try_for_each(|x| substitute(x, vars)),
        serde_json::Value::Object(m) => m.values_mut().try_for_each(|x| substitute(x, vars)),
        _ => Ok(()),
    }
}

/// The variables with `$name`s in their values substituted (`"out_ply": "$out/x.ply"`);
/// variables that refer to each other in a loop are an error naming the loop.
fn resolve_vars(raw: &BTreeMap<String, String>) -> Result<BTreeMap<String, String>, String> {
    let mut done = BTreeMap::new();
    for name in raw.keys() {
        resolve_var(name, raw, &mut done, &mut Vec::new())?;
    }
    Ok(done)
}

fn resolve_var(
    name: &str,
    raw: &BTreeMap<String, String>,
    done: &mut BTreeMap<String, String>,
    stack: &mut Vec<String>,
) -> Result<(), String> {
    if done.contains_key(name) {
        return Ok(());
    }
    if let Some(i) = stack.iter().position(|s| s == name) {
        let chain: Vec<String> = stack[i..].iter().map(|s| format!("${s}")).collect();
        return Err(format!(
            "variables refer to each other in a loop: {} -> ${name}",
            chain.join(" -> ")
        ));
    }
    let Some(v) = raw.get(name) else {
        return Ok(()); // unset: the parameter that uses it reports it
    };
    stack.push(name.to_string());
    let value = expand_with(v, &mut |n: &str| {
        resolve_var(n, raw, done, stack)?;
        done.get(n)
            .cloned()
            .ok_or_else(|| format!("variable `${n}` (used in the value of `${name}`) is not set"))
    })
    .map_err(|e| {
        if e.starts_with("variables refer") || e.starts_with("variable `$") {
            e
        } else {
            format!("variable `${name}`: {e}")
        }
    })?;
    stack.pop();
    done.insert(name.to_string(), value);
    Ok(())
}

fn expand(s: &str, vars: &BTreeMap<String, String>) -> Result<String, String> {
    expand_with(s, &mut |name: &str| {
        vars.get(name).cloned().ok_or_else(|| {
            let flag = match name {
                "input" => " (pass --input FILE)",
                "out" => " (pass --out DIR)",
                _ => "",
            };
            format!("variable `${name}` is not set{flag}; give it in the graph's `vars` or with --var {name}=VALUE")
        })
    })
}

/// Substitute `$name` / `${name}` in `s` through `lookup`; `$$` is a literal `$`.
fn expand_with(
    s: &str,
    lookup: &mut dyn FnMut(&str) -> Result<String, String>,
) -> Result<String, String> {
    let mut out = String::new();
    let mut rest = s;
    while let Some(i) = rest.find('$') {
        out.push_str(&rest[..i]);
        rest = &rest[i + 1..];
        if let Some(r) = rest.strip_prefix('$') {
            out.push('$');
            rest = r;
            continue;
        }
        let (name, after) = if let Some(r) = rest.strip_prefix('{') {
            let end = r
                .find('}')
                .ok_or_else(|| format!("unclosed `${{` in \"{s}\""))?;
            (&r[..end], &r[end + 1..])
        } else {
            let end = rest
                .find(|c: char| !(c.is_alphanumeric() || c == '_'))
                .unwrap_or(rest.len());
            (&rest[..end], &rest[end..])
        };
        if name.is_empty() {
            return Err(format!(
                "a lone `$` in \"{s}\" (write `$$` for a dollar sign)"
            ));
        }
        out.push_str(&lookup(name)?);
        rest = after;
    }
    out.push_str(rest);
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
        let p = dir.join(name);
        std::fs::write(&p, text).unwrap();
        p
    }

    const BASE: &str = r#"Graph(
    name: "base",
    vars: {"input": "default.ply"},
    nodes: [
        Node(id: "read", stage: ReadCloud(path: "$input")),
        Node(id: "voxel", stage: VoxelGrid(leaf: 1.0), inputs: {"cloud": "read.cloud"}),
        Node(id: "detect", stage: BetaDetector(radius: 2.0), inputs: {"cloud": "voxel.cloud"}),
    ],
)"#;

    #[test]
    fn variants_replace_set_add_remove_and_chain() {
        let d = tempfile::tempdir().unwrap();
        write(d.path(), "base.ron", BASE);
        write(
            d.path(),
            "v1.ron",
            r#"Variant(base: "base.ron", name: "v1", replace: {"detect": EntropyDetector(bins: 16)}, set: {"voxel.leaf": 0.8})"#,
        );
        let p = write(
            d.path(),
            "v2.ron",
            r#"Variant(base: "v1.ron", add: [Node(id: "extra", stage: Merge(), inputs: {"clouds": ["voxel"]})], remove: ["read"], rewire: {"voxel.cloud": "extra.cloud"})"#,
        );
        let g = LoadedGraph::load(&p).unwrap();
        assert_eq!(g.def.name, "v1");
        let ids: Vec<_> = g.def.nodes.iter().map(|n| n.id.as_str()).collect();
        assert_eq!(ids, ["voxel", "detect", "extra"]);
        assert_eq!(g.def.nodes[1].stage.name, "EntropyDetector");
        assert_eq!(g.def.nodes[0].stage.params["leaf"], serde_json::json!(0.8));
        assert_eq!(g.def.nodes[0].inputs["cloud"].0[0].node, "extra");
        assert_eq!(g.sources.len(), 3);
    }

    #[test]
    fn variant_naming_a_missing_node_points_at_the_variant_line() {
        let d = tempfile::tempdir().unwrap();
        write(d.path(), "base.ron", BASE);
        let p = write(
            d.path(),
            "v.ron",
            "Variant(\n  base: \"base.ron\",\n  set: {\"voxl.leaf\": 2.0},\n)",
        );
        let e = LoadedGraph::load(&p).unwrap_err().to_string();
        assert!(e.contains("v.ron:3:9"), "{e}");
        assert!(e.contains("did you mean `voxel`"), "{e}");
    }

    #[test]
    fn variant_loops_are_refused() {
        let d = tempfile::tempdir().unwrap();
        write(d.path(), "a.ron", r#"Variant(base: "b.ron")"#);
        let p = write(d.path(), "b.ron", r#"Variant(base: "a.ron")"#);
        let e = LoadedGraph::load(&p).unwrap_err().to_string();
        assert!(e.contains("loops"), "{e}");
    }

    #[test]
    fn overrides_and_variables() {
        let mut g = LoadedGraph::from_text(BASE, Path::new("base.ron")).unwrap();
        let mut o = Overrides::default();
        o.set.push(Overrides::parse_set("voxel.leaf=0.5").unwrap());
        o.vars.insert("input".into(), "scan.ply".into());
        g.apply(&o).unwrap();
        assert_eq!(
            g.def.nodes[0].stage.params["path"],
            serde_json::json!("scan.ply")
        );
        assert_eq!(g.def.nodes[1].stage.params["leaf"], serde_json::json!(0.5));
        assert_eq!(g.def.vars["input"], "scan.ply");
    }

    #[test]
    fn nested_parameters_are_set_inside_their_table() {
        let mut g = LoadedGraph::from_text(BASE, Path::new("base.ron")).unwrap();
        let mut o = Overrides::default();
        for kv in [
            "voxel.fit.plates.seam=1",
            "voxel.fit.pipes=3",
            "voxel.fit.plates.step=0.5",
        ] {
            o.set.push(Overrides::parse_set(kv).unwrap());
        }
        g.apply(&o).unwrap();
        assert_eq!(
            g.def.nodes[1].stage.params["fit"],
            serde_json::json!({"plates": {"seam": 1, "step": 0.5}, "pipes": 3})
        );
        let mut o = Overrides::default();
        o.set
            .push(Overrides::parse_set("voxel.fit.pipes.eps=2").unwrap());
        let e = g.apply(&o).unwrap_err().to_string();
        assert!(e.contains("`fit.pipes` is 3, not a table"), "{e}");
        let mut o = Overrides::default();
        o.set
            .push(Overrides::parse_set("voxel.fit..eps=2").unwrap());
        assert!(g.apply(&o).is_err());
    }

    #[test]
    fn missing_variable_names_node_param_and_flag() {
        let text = BASE.replace(r#"vars: {"input": "default.ply"},"#, "");
        let mut g = LoadedGraph::from_text(&text, Path::new("g.ron")).unwrap();
        let e = g.apply(&Overrides::default()).unwrap_err().to_string();
        assert!(e.contains("g.ron:5:"), "{e}");
        assert!(e.contains("node `read`"), "{e}");
        assert!(e.contains("--input"), "{e}");
    }

    #[test]
    fn expand_variables() {
        let vars: BTreeMap<String, String> = [("a".to_string(), "x".to_string())].into();
        assert_eq!(expand("$a/${a}.ply $$5", &vars).unwrap(), "x/x.ply $5");
        assert!(expand("$b", &vars).is_err());
        assert!(expand("${a", &vars).is_err());
    }

    #[test]
    fn a_bad_replace_or_set_in_a_variant_points_at_the_variant_not_the_base() {
        let d = tempfile::tempdir().unwrap();
        write(d.path(), "base.ron", BASE);
        let p = write(
            d.path(),
            "v.ron",
            "Variant(\n  base: \"base.ron\",\n  replace: {\"voxel\": VoxelGrid(leaf: 0)},\n  set: {\"detect.radius\": -1.0},\n)",
        );
        let g = LoadedGraph::load(&p).unwrap();
        let at = |id: &str| g.node_location(id).unwrap().to_string();
        assert!(at("voxel").ends_with("v.ron:3:13"), "{}", at("voxel"));
        assert!(at("detect").ends_with("v.ron:4:9"), "{}", at("detect"));
        assert!(at("read").ends_with("base.ron:5:14"), "{}", at("read"));
    }

    #[test]
    fn deep_acyclic_variant_chains_load_and_too_deep_ones_say_so() {
        let d = tempfile::tempdir().unwrap();
        write(d.path(), "v0.ron", BASE);
        for i in 1..=40 {
            write(
                d.path(),
                &format!("v{i}.ron"),
                &format!("Variant(base: \"v{}.ron\")", i - 1),
            );
        }
        let g = LoadedGraph::load(&d.path().join("v34.ron")).unwrap();
        assert_eq!(g.sources.len(), 35);
        for i in 41..=MAX_VARIANT_DEPTH + 1 {
            write(
                d.path(),
                &format!("v{i}.ron"),
                &format!("Variant(base: \"v{}.ron\")", i - 1),
            );
        }
        let top = d.path().join(format!("v{}.ron", MAX_VARIANT_DEPTH + 1));
        let e = LoadedGraph::load(&top).unwrap_err().to_string();
        assert!(e.contains("deeper than 64"), "{e}");
        assert!(!e.contains("loops"), "{e}");
    }

    #[test]
    fn a_base_that_never_ends_is_refused_at_the_graph_size_limit() {
        let d = tempfile::tempdir().unwrap();
        let p = write(d.path(), "v.ron", r#"Variant(base: "/dev/zero")"#);
        let e = LoadedGraph::load(&p).unwrap_err().to_string();
        assert!(
            e.contains("/dev/zero") && e.contains("larger than 16.0 MiB"),
            "{e}"
        );
    }

    #[test]
    fn variables_expand_inside_variables_and_loops_are_named() {
        let text = BASE.replace(
            r#"vars: {"input": "default.ply"},"#,
            r#"vars: {"input": "$dir/scan.ply", "dir": "/data"},"#,
        );
        let mut g = LoadedGraph::from_text(&text, Path::new("g.ron")).unwrap();
        g.apply(&Overrides::default()).unwrap();
        assert_eq!(
            g.def.nodes[0].stage.params["path"],
            serde_json::json!("/data/scan.ply")
        );
        let text = BASE.replace(
            r#"vars: {"input": "default.ply"},"#,
            r#"vars: {"input": "$a", "a": "$b", "b": "$a"},"#,
        );
        let mut g = LoadedGraph::from_text(&text, Path::new("g.ron")).unwrap();
        let e = g.apply(&Overrides::default()).unwrap_err().to_string();
        assert!(e.contains("in a loop: $a -> $b -> $a"), "{e}");
        assert!(e.contains("g.ron:3:"), "{e}");
    }

    #[test]
    fn set_values_no_parameter_can_take_are_refused() {
        for v in ["NaN", "inf", "1e400", "-inf"] {
            let e = Overrides::parse_set(&format!("voxel.leaf={v}")).unwrap_err();
            assert!(e.contains("expected a finite number"), "{v}: {e}");
        }
        let (_, v) = Overrides::parse_set(&format!("a.k={}", u64::MAX)).unwrap();
        assert_eq!(v, serde_json::json!(u64::MAX));
    }

    #[test]
    fn bad_set_syntax() {
        assert!(Overrides::parse_set("leaf=1").is_err());
        assert!(Overrides::parse_set("voxel.leaf").is_err());
    }
}
