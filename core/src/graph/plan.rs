//! Validation and planning: the typed DAG that the runner executes.
//!
//! Every problem is collected (unknown stages and parameters, dangling or mistyped edges,
//! unconnected inputs, cycles) so a user fixes a graph in one pass, as dora's validator does.

use std::collections::{BTreeMap, HashMap, HashSet};
use std::fmt::Write as _;
use std::hash::{DefaultHasher, Hash, Hasher};

use petgraph::algo::{tarjan_scc, toposort};
use petgraph::graph::{DiGraph, NodeIndex};

use super::file::{GraphDef, NodeDef, SourceRef, StageSpec};
use super::load::LoadedGraph;
use super::{GraphError, Problem};
use crate::registry::{Registry, nearest};
use crate::stage::{PortSpec, Stage};

/// An edge into a node: from `src`'s output `src_port`.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct Edge {
    pub src: usize,
    pub src_port: String,
}

/// One node, ready to run.
#[derive(Debug)]
pub struct PlanNode {
    pub id: String,
    pub stage: Box<dyn Stage>,
    /// Input port → edges feeding it (several for a `many` port).
    pub inputs: BTreeMap<String, Vec<Edge>>,
    pub outputs: Vec<PortSpec>,
}

/// A validated graph: nodes, a topological order, and the effective graph.
#[derive(Debug)]
pub struct Plan {
    pub name: String,
    pub nodes: Vec<PlanNode>,
    /// Node indices in an order where every node comes after its inputs.
    pub order: Vec<usize>,
    /// The graph with every parameter spelled out (defaults included), variables substituted.
    pub effective: GraphDef,
}

impl Plan {
    /// Validate `g` against `registry` and build the plan, in the module doc's steps: node
    /// ids, stages (with their parameters), edges, cycles; every problem of every step is
    /// collected before the verdict.
    pub fn build(g: &LoadedGraph, registry: &Registry) -> Result<Self, GraphError> {
        let def = &g.def;
        let mut check = Check {
            g,
            problems: Vec::new(),
        };
        let index = check.ids();
        let stages = check.stages(registry);
        let outputs: Vec<Option<Vec<PortSpec>>> = stages
            .iter()
            .map(|s| s.as_ref().map(|s| s.outputs()))
            .collect();
        let inputs = check.edges(&index, &stages, &outputs);
        let order = check.order(&inputs);
        if !check.problems.is_empty() {
            return Err(GraphError::Invalid(check.problems));
        }
        let nodes: Vec<PlanNode> = def
            .nodes
            .iter()
            .zip(stages)
            .zip(inputs)
            .zip(outputs)
            .map(|(((n, s), ins), outs)| PlanNode {
                id: n.id.clone(),
                stage: s.expect("checked above"),
                inputs: ins,
                outputs: outs.expect("checked above"),
            })
            .collect();
        let effective = effective_graph(def, &nodes);
        Ok(Plan {
            name: def.name.clone(),
            nodes,
            order,
            effective,
        })
    }

    /// Index of node `id`.
    pub fn index_of(&self, id: &str) -> Option<usize> {
        self.nodes.iter().position(|n| n.id == id)
    }

    /// For each node, the indices of the nodes that consume its outputs.
    pub fn consumers(&self) -> Vec<Vec<usize>> {
        let mut c = vec![Vec::new(); self.nodes.len()];
        for (i, n) in self.nodes.iter().enumerate() {
            for e in n.inputs.values().flatten() {
                if !c[e.src].contains(&i) {
                    c[e.src].push(i);
                }
            }
        }
        c
    }

    /// A structural key per node: equal keys mean the same stage, the same parameters and
    /// the same upstream, so the node computes the same value (used to share work between
    /// graphs in A/B runs).
    pub fn node_keys(&self) -> Vec<u64> {
        let mut keys = vec![0u64; self.nodes.len()];
        for &i in &self.order {
            let n = &self.nodes[i];
            let mut h = DefaultHasher::new();
            n.stage.stage_name().hash(&mut h);
            n.stage.params_json().to_string().hash(&mut h);
            for (port, edges) in &n.inputs {
                port.hash(&mut h);
                for e in edges {
                    keys[e.src].hash(&mut h);
                    e.src_port.hash(&mut h);
                }
            }
            keys[i] = h.finish();
        }
        keys
    }

    /// The plan as text, for `seamflow check`: nodes in run order with ports and types.
    pub fn describe(&self) -> String {
        let mut s = format!(
            "graph `{}`: {} nodes, in run order\n",
            self.name,
            self.nodes.len()
        );
        for (k, &i) in self.order.iter().enumerate() {
            let n = &self.nodes[i];
            let _ = writeln!(s, "{:>3}. {} ({})", k + 1, n.id, n.stage.stage_name());
            for spec in n.stage.inputs() {
                let from = n
                    .inputs
                    .get(&spec.name)
                    .map(|es| {
                        es.iter()
                            .map(|e| format!("{}.{}", self.nodes[e.src].id, e.src_port))
                            .collect::<Vec<_>>()
                            .join(", ")
                    })
                    .unwrap_or_else(|| "(not connected)".into());
                let _ = writeln!(
                    s,
                    "       in  {:<10} {:<10} <- {from}",
                    spec.name,
                    spec.ty.to_string()
                );
            }
            for spec in &n.outputs {
                let _ = writeln!(s, "       out {:<10} {}", spec.name, spec.ty);
            }
        }
        s
    }

    /// Graphviz DOT, for `seamflow dot`.
    pub fn to_dot(&self) -> String {
        let q = |s: &str| format!("\"{}\"", s.replace('\\', "\\\\").replace('"', "\\\""));
        let mut s = format!(
            "digraph {} {{\n  rankdir=LR;\n  node [shape=box, fontname=\"Helvetica\"];\n",
            q(&self.name)
        );
        for n in &self.nodes {
            let _ = writeln!(
                s,
                "  {} [label={}];",
                q(&n.id),
                q(&format!("{}\n{}", n.id, n.stage.stage_name()))
            );
        }
        for n in &self.nodes {
            for (port, edges) in &n.inputs {
                for e in edges {
                    let _ = writeln!(
                        s,
                        "  {} -> {} [label={}];",
                        q(&self.nodes[e.src].id),
                        q(&n.id),
                        q(&format!("{} → {port}", e.src_port))
                    );
                }
            }
        }
        s.push_str("}\n");
        s
    }
}

/// The graph with every parameter spelled out as the stages read them (defaults included).
fn effective_graph(def: &GraphDef, nodes: &[PlanNode]) -> GraphDef {
    GraphDef {
        name: def.name.clone(),
        doc: def.doc.clone(),
        plugins: def.plugins.clone(),
        vars: def.vars.clone(),
        nodes: def
            .nodes
            .iter()
            .zip(nodes)
            .map(|(n, p)| NodeDef {
                id: n.id.clone(),
                stage: StageSpec {
                    name: n.stage.name.clone(),
                    params: match p.stage.params_json() {
                        serde_json::Value::Object(m) => m,
                        _ => n.stage.params.clone(),
                    },
                },
                inputs: n.inputs.clone(),
            })
            .collect(),
    }
}

/// One validation of a graph: the steps of [`Plan::build`], each adding what it finds to
/// one problem list.
struct Check<'g> {
    g: &'g LoadedGraph,
    problems: Vec<Problem>,
}

impl<'g> Check<'g> {
    /// A problem of node `id`, pointed at the node.
    fn problem(&mut self, id: &str, msg: String) {
        self.problems.push(Problem {
            loc: self.g.node_location(id),
            node: Some(id.to_string()),
            msg,
        });
    }

    /// Node ids: well-formed and unique; id → node index.
    fn ids(&mut self) -> HashMap<&'g str, usize> {
        let def = &self.g.def;
        let mut index: HashMap<&str, usize> = HashMap::new();
        for (i, n) in def.nodes.iter().enumerate() {
            if n.id.is_empty() || n.id.contains('.') || n.id.contains(char::is_whitespace) {
                self.problem(
                    &n.id,
                    "a node id must be non-empty, without `.` or spaces".into(),
                );
            }
            if index.insert(&n.id, i).is_some() {
                self.problem(&n.id, "two nodes have this id".into());
            }
        }
        if def.nodes.is_empty() {
            self.problems.push(Problem {
                loc: None,
                node: None,
                msg: "the graph has no nodes".into(),
            });
        }
        index
    }

    /// Each node's stage, made from its name and parameters (`None` where that failed).
    fn stages(&mut self, registry: &Registry) -> Vec<Option<Box<dyn Stage>>> {
        let g = self.g;
        g.def
            .nodes
            .iter()
            .map(
                |n| match registry.instantiate(&n.stage.name, &n.stage.params) {
                    Ok(s) => Some(s),
                    Err(e) => {
                        // a parameter's problem points at the parameter, where it is in a file
                        let (loc, from_args) = match e.param() {
                            Some(p) => {
                                let key = format!("{}.{p}", n.id);
                                let by_args = g.set_by_args.contains(&key);
                                (g.param_location(&n.id, p), by_args.then_some(key))
                            }
                            None => (g.node_location(&n.id), None),
                        };
                        self.problems.push(Problem {
                            loc,
                            node: Some(n.id.clone()),
                            msg: match from_args {
                                Some(k) => format!("{e} (set by --set {k})"),
                                None => e.to_string(),
                            },
                        });
                        None
                    }
                },
            )
            .collect()
    }

    /// Each node's input edges: ports that exist, sources that exist and give the port's
    /// type, one edge where the port takes one, each source once, every required input
    /// connected.
    fn edges(
        &mut self,
        index: &HashMap<&str, usize>,
        stages: &[Option<Box<dyn Stage>>],
        outputs: &[Option<Vec<PortSpec>>],
    ) -> Vec<BTreeMap<String, Vec<Edge>>> {
        let def = &self.g.def;
        let mut inputs: Vec<BTreeMap<String, Vec<Edge>>> = vec![BTreeMap::new(); def.nodes.len()];
        for (i, n) in def.nodes.iter().enumerate() {
            let Some(stage) = &stages[i] else { continue };
            let in_specs = stage.inputs();
            for (port, sources) in &n.inputs {
                let Some(spec) = in_specs.iter().find(|p| &p.name == port) else {
                    let names: Vec<&str> = in_specs.iter().map(|p| p.name.as_str()).collect();
                    self.problem(
                        &n.id,
                        format!(
                            "{} has no input port `{port}`{}; its inputs are: {}",
                            n.stage.name,
                            suggest(port, &names),
                            list(&names)
                        ),
                    );
                    continue;
                };
                if sources.0.len() > 1 && !spec.many {
                    self.problem(
                        &n.id,
                        format!(
                            "input `{port}` takes one edge, but {} are wired to it",
                            sources.0.len()
                        ),
                    );
                }
                for src in &sources.0 {
                    if let Some(e) = self.edge(n, port, spec, src, index, outputs) {
                        inputs[i].entry(port.clone()).or_default().push(e);
                    }
                }
                if let Some(edges) = inputs[i].get(port) {
                    self.repeated_sources(n, port, edges);
                }
            }
            for spec in &in_specs {
                if !spec.optional && !n.inputs.contains_key(&spec.name) {
                    self.problem(
                        &n.id,
                        format!("input `{}` ({}) is not connected", spec.name, spec.ty),
                    );
                }
            }
        }
        inputs
    }

    /// The edge from `src` into `n`'s input `port` (`spec`), if `src` names an existing node
    /// and output of the port's type.
    fn edge(
        &mut self,
        n: &NodeDef,
        port: &str,
        spec: &PortSpec,
        src: &SourceRef,
        index: &HashMap<&str, usize>,
        outputs: &[Option<Vec<PortSpec>>],
    ) -> Option<Edge> {
        let def = &self.g.def;
        let Some(&j) = index.get(src.node.as_str()) else {
            let ids: Vec<&str> = def.nodes.iter().map(|n| n.id.as_str()).collect();
            self.problem(
                &n.id,
                format!(
                    "input `{port}` comes from `{src}`, but there is no node `{}`{}",
                    src.node,
                    suggest(&src.node, &ids)
                ),
            );
            return None;
        };
        let outs = outputs[j].as_ref()?;
        let out = match &src.port {
            Some(p) => outs.iter().find(|o| &o.name == p),
            None if outs.len() == 1 => outs.first(),
            None => {
                let names: Vec<&str> = outs.iter().map(|p| p.name.as_str()).collect();
                self.problem(
                    &n.id,
                    format!(
                        "input `{port}` comes from `{src}`, which has several outputs ({}): name one, as `{}.{}`",
                        list(&names),
                        src.node,
                        names.first().unwrap_or(&"")
                    ),
                );
                return None;
            }
        };
        let Some(out) = out else {
            let names: Vec<&str> = outs.iter().map(|p| p.name.as_str()).collect();
            self.problem(
                &n.id,
                format!(
                    "input `{port}` comes from `{src}`, but {} has no output `{}`{}; its outputs are: {}",
                    def.nodes[j].stage.name,
                    src.port.as_deref().unwrap_or(""),
                    suggest(src.port.as_deref().unwrap_or(""), &names),
                    list(&names)
                ),
            );
            return None;
        };
        if out.ty != spec.ty {
            self.problem(
                &n.id,
                format!(
                    "input `{port}` expects {}, but `{src}` gives {}",
                    spec.ty, out.ty
                ),
            );
            return None;
        }
        Some(Edge {
            src: j,
            src_port: out.name.clone(),
        })
    }

    /// A source listed twice on a fan-in port is its value twice (a Merge listing one cloud
    /// 100,000 times grows without bound): always a mistake.
    fn repeated_sources(&mut self, n: &NodeDef, port: &str, edges: &[Edge]) {
        let mut seen = HashSet::new();
        let repeats: Vec<&Edge> = edges
            .iter()
            .filter(|e| !seen.insert((e.src, e.src_port.as_str())))
            .collect();
        if let Some(e) = repeats.first() {
            let msg = format!(
                "input `{port}` lists `{}.{}` {} times: list each source once",
                self.g.def.nodes[e.src].id,
                e.src_port,
                edges
                    .iter()
                    .filter(|x| x.src == e.src && x.src_port == e.src_port)
                    .count()
            );
            self.problem(&n.id, msg);
        }
    }

    /// A topological order of the nodes, or (empty) a problem per cycle.
    fn order(&mut self, inputs: &[BTreeMap<String, Vec<Edge>>]) -> Vec<usize> {
        let def = &self.g.def;
        let mut dag: DiGraph<usize, ()> = DiGraph::new();
        let ix: Vec<NodeIndex> = (0..def.nodes.len()).map(|i| dag.add_node(i)).collect();
        for (i, ins) in inputs.iter().enumerate() {
            for e in ins.values().flatten() {
                dag.add_edge(ix[e.src], ix[i], ());
            }
        }
        match toposort(&dag, None) {
            Ok(o) => o.into_iter().map(|n| dag[n]).collect(),
            Err(_) => {
                for scc in tarjan_scc(&dag) {
                    let looped = scc.len() > 1 || dag.contains_edge(scc[0], scc[0]);
                    if looped {
                        let mut ids: Vec<&str> =
                            scc.iter().map(|&n| def.nodes[dag[n]].id.as_str()).collect();
                        ids.reverse();
                        self.problems.push(Problem {
                            loc: self.g.node_location(ids[0]),
                            node: None,
                            msg: format!(
                                "the graph has a cycle through {}",
                                ids.iter()
                                    .map(|s| format!("`{s}`"))
                                    .collect::<Vec<_>>()
                                    .join(" -> ")
                            ),
                        });
                    }
                }
                Vec::new()
            }
        }
    }
}

fn list(names: &[&str]) -> String {
    if names.is_empty() {
        "(none)".into()
    } else {
        names
            .iter()
            .map(|n| format!("`{n}`"))
            .collect::<Vec<_>>()
            .join(", ")
    }
}

fn suggest(name: &str, names: &[&str]) -> String {
    match nearest(name, names.iter().copied()).first() {
        Some(s) => format!(" (did you mean `{s}`?)"),
        None => String::new(),
    }
}

#[cfg(test)]
mod tests {
    use std::path::Path;

    use super::*;
    use crate::graph::Overrides;

    fn plan(text: &str) -> Result<Plan, GraphError> {
        let g = LoadedGraph::from_text(text, Path::new("t.ron"))?;
        Plan::build(&g, &Registry::builtin())
    }

    fn problems(text: &str) -> Vec<String> {
        plan(text).unwrap_err().problems()
    }

    #[test]
    fn a_valid_graph_plans_in_dependency_order() {
        let p = plan(
            r#"Graph(name: "t", nodes: [
                Node(id: "sink", stage: TestSink(), inputs: {"clouds": ["a", "b.cloud"]}),
                Node(id: "b", stage: TestScale(), inputs: {"cloud": "a"}),
                Node(id: "a", stage: TestSource(n: 3)),
            ])"#,
        )
        .unwrap();
        let ids: Vec<&str> = p.order.iter().map(|&i| p.nodes[i].id.as_str()).collect();
        assert_eq!(ids, ["a", "b", "sink"]);
        assert!(p.describe().contains("in  clouds"));
        assert!(p.to_dot().contains("\"a\" -> \"b\""));
        // defaults are spelled out in the effective graph
        assert_eq!(
            p.effective.nodes[1].stage.params["factor"],
            serde_json::json!(2.0)
        );
    }

    #[test]
    fn a_bad_parameter_points_at_its_own_line_in_the_graph_in_a_variant_and_on_the_command_line() {
        let d = tempfile::tempdir().unwrap();
        let base = d.path().join("g.ron");
        std::fs::write(
            &base,
            "Graph(nodes: [\n    Node(id: \"a\", stage: TestSource()),\n    Node(\n        id: \"b\",\n        stage: TestScale(\n            fail: \"\",\n            factor: \"x\",\n        ),\n        inputs: {\"cloud\": \"a\"},\n    ),\n])",
        )
        .unwrap();
        let reg = Registry::builtin();
        let errors = |g: &LoadedGraph| Plan::build(g, &reg).unwrap_err().to_string();
        // the graph file: the parameter's line and column, and the parameter named
        let g = LoadedGraph::load(&base).unwrap();
        let e = errors(&g);
        assert!(
            e.contains("g.ron:7:13: node `b`: stage `TestScale`: parameter `factor`: invalid type"),
            "{e}"
        );
        // a variant's `set:` of that parameter: the variant's line
        let v = d.path().join("v.ron");
        std::fs::write(
            &v,
            "Variant(\n  base: \"g.ron\",\n  set: {\n    \"b.panic\": false,\n    \"b.factor\": \"y\",\n  },\n)",
        )
        .unwrap();
        let e = errors(&LoadedGraph::load(&v).unwrap());
        assert!(e.contains("v.ron:5:5: node `b`"), "{e}");
        assert!(
            e.contains("parameter `factor`: invalid type: string \"y\""),
            "{e}"
        );
        // a variant setting another parameter leaves the bad one at its base line
        std::fs::write(
            &v,
            "Variant(\n  base: \"g.ron\",\n  set: {\"b.panic\": false},\n)",
        )
        .unwrap();
        let e = errors(&LoadedGraph::load(&v).unwrap());
        assert!(e.contains("g.ron:7:13: node `b`"), "{e}");
        // an unknown parameter set by a variant: the variant's line
        std::fs::write(
            &v,
            "Variant(\n  base: \"g.ron\",\n  set: {\"b.factr\": 1.0},\n)",
        )
        .unwrap();
        let e = errors(&LoadedGraph::load(&v).unwrap());
        assert!(
            e.contains("v.ron:3:9: node `b`: stage `TestScale` has no parameter `factr`"),
            "{e}"
        );
        // on the command line: no file line, the flag named
        let mut g = LoadedGraph::load(&base).unwrap();
        let mut o = Overrides::default();
        o.set.push(Overrides::parse_set("b.factor=z").unwrap());
        g.apply(&o).unwrap();
        let e = errors(&g);
        assert!(!e.contains("g.ron:"), "{e}");
        assert!(
            e.contains("node `b`") && e.contains("(set by --set b.factor)"),
            "{e}"
        );
    }

    #[test]
    fn every_problem_is_reported_with_its_place() {
        let text = r#"Graph(nodes: [
    Node(id: "a", stage: TestSorce()),
    Node(id: "b", stage: TestScale(factr: 2.0), inputs: {"cloud": "a"}),
    Node(id: "c", stage: TestSource(spacing: -1.0)),
    Node(id: "d", stage: TestScale(), inputs: {"cloud": "zz.cloud"}),
    Node(id: "e", stage: TestScale()),
    Node(id: "f", stage: TestScale(), inputs: {"cloud": "s.metrics"}),
    Node(id: "s", stage: TestSink(), inputs: {"clouds": ["c"], "extar": "s"}),
])"#;
        let p = problems(text);
        let all = p.join("\n");
        assert!(
            all.contains(
                "t.ron:2:10: node `a`: unknown stage `TestSorce` (did you mean `TestSource`"
            ),
            "{all}"
        );
        assert!(
            all.contains(
                "node `b`: stage `TestScale` has no parameter `factr` (did you mean `factor`?)"
            ),
            "{all}"
        );
        assert!(all.contains("t.ron:4:"), "{all}");
        assert!(
            all.contains("t.ron:4:") && all.contains("parameter `spacing`: must be > 0 mm, got -1"),
            "{all}"
        );
        assert!(
            all.contains(
                "node `d`: input `cloud` comes from `zz.cloud`, but there is no node `zz`"
            ),
            "{all}"
        );
        assert!(
            all.contains("node `e`: input `cloud` (Cloud) is not connected"),
            "{all}"
        );
        assert!(
            all.contains("node `f`: input `cloud` expects Cloud, but `s.metrics` gives Metrics"),
            "{all}"
        );
        assert!(
            all.contains("no input port `extar` (did you mean `extra`?)"),
            "{all}"
        );
        assert_eq!(p.len(), 7, "{all}");
    }

    #[test]
    fn cycles_name_their_nodes() {
        let p = problems(
            r#"Graph(nodes: [
                Node(id: "src", stage: TestSource()),
                Node(id: "x", stage: TestScale(), inputs: {"cloud": "z"}),
                Node(id: "y", stage: TestScale(), inputs: {"cloud": "x"}),
                Node(id: "z", stage: TestScale(), inputs: {"cloud": "y"}),
            ])"#,
        );
        assert_eq!(p.len(), 1);
        assert!(p[0].contains("cycle through"), "{p:?}");
        for id in ["`x`", "`y`", "`z`"] {
            assert!(p[0].contains(id), "{p:?}");
        }
        assert!(!p[0].contains("`src`"));
    }

    #[test]
    fn duplicate_ids_and_fan_in_into_a_single_port() {
        let p = problems(
            r#"Graph(nodes: [
                Node(id: "a", stage: TestSource()),
                Node(id: "a", stage: TestSource()),
                Node(id: "b", stage: TestScale(), inputs: {"cloud": ["a", "a"]}),
            ])"#,
        );
        let all = p.join("\n");
        assert!(all.contains("two nodes have this id"), "{all}");
        assert!(all.contains("takes one edge, but 2 are wired"), "{all}");
    }

    #[test]
    fn a_fan_in_listing_one_source_many_times_is_refused() {
        // The fuzzer's Merge with "r.cloud" 100,000 times: accepted by `check`, then 2.8 GB.
        let list = vec!["\"a.cloud\""; 100_000].join(", ");
        let p = problems(&format!(
            r#"Graph(nodes: [
                Node(id: "a", stage: TestSource()),
                Node(id: "b", stage: TestSource()),
                Node(id: "sink", stage: TestSink(), inputs: {{"clouds": ["b", {list}]}}),
            ])"#
        ));
        let all = p.join("\n");
        assert!(all.contains("lists `a.cloud` 100000 times"), "{all}");
    }

    #[test]
    fn ambiguous_source_without_port() {
        // TestSink has one output, so `s` alone is fine; check the message for a named miss
        let p = problems(
            r#"Graph(nodes: [
                Node(id: "a", stage: TestSource()),
                Node(id: "b", stage: TestScale(), inputs: {"cloud": "a.clud"}),
            ])"#,
        );
        assert!(
            p[0].contains("has no output `clud` (did you mean `cloud`?)"),
            "{p:?}"
        );
    }

    #[test]
    fn set_override_with_unknown_param_is_caught_at_plan_time() {
        let mut g = LoadedGraph::from_text(
            r#"Graph(nodes: [Node(id: "a", stage: TestSource())])"#,
            Path::new("t.ron"),
        )
        .unwrap();
        let mut o = Overrides::default();
        o.set.push(Overrides::parse_set("a.nn=3").unwrap());
        g.apply(&o).unwrap();
        let e = Plan::build(&g, &Registry::builtin())
            .unwrap_err()
            .to_string();
        assert!(e.contains("no parameter `nn` (did you mean `n`?)"), "{e}");
    }

    #[test]
    fn wrong_parameter_type_is_named() {
        let p = problems(r#"Graph(nodes: [Node(id: "a", stage: TestSource(n: "many"))])"#);
        assert!(
            p[0].contains("t.ron:1:47: node `a`: stage `TestSource`: parameter `n`: invalid type"),
            "{p:?}"
        );
    }

    #[test]
    fn effective_graph_reproduces_the_plan() {
        let p = plan(
            r#"Graph(name: "t", vars: {"k": "v"}, nodes: [
                Node(id: "a", stage: TestSource(n: 3)),
                Node(id: "b", stage: TestScale(factor: 0.5), inputs: {"cloud": "a"}),
                Node(id: "s", stage: TestSink(path: "x.txt"), inputs: {"clouds": ["a", "b"]}),
            ])"#,
        )
        .unwrap();
        let text = p.effective.to_ron();
        let q = plan(&text).unwrap();
        assert_eq!(p.node_keys(), q.node_keys(), "{text}");
        assert_eq!(p.effective, q.effective);
    }

    #[test]
    fn node_keys_differ_when_params_or_upstream_differ() {
        let a = plan(r#"Graph(nodes: [Node(id: "a", stage: TestSource(n: 3)), Node(id: "b", stage: TestScale(), inputs: {"cloud": "a"})])"#).unwrap();
        let b = plan(r#"Graph(nodes: [Node(id: "a", stage: TestSource(n: 4)), Node(id: "b", stage: TestScale(), inputs: {"cloud": "a"})])"#).unwrap();
        let (ka, kb) = (a.node_keys(), b.node_keys());
        assert_ne!(ka[0], kb[0]);
        assert_ne!(ka[1], kb[1], "same stage, different upstream");
    }
}
