//! Several plans as one DAG, so that what they have in common is computed once.
//!
//! Two nodes are the same node when they run the same stage with the same parameters (as
//! spelled out in the effective graph, defaults included) on the same merged upstream values,
//! port for port — the same rule as [`Plan::node_keys`], but compared exactly rather than by
//! hash, so a hash collision can never merge two different nodes. Node ids do not matter: a
//! variant that renames a node still shares it.
//!
//! Nodes without output ports (the writers) are never shared: each plan writes its own files
//! into its own output folder. With [`MergeOptions::prune_sinks`] they are dropped instead.

use std::collections::{BTreeMap, HashMap};

use crate::graph::Plan;

/// An edge of the merged DAG: output `port` of merged node `src`.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct MergedEdge {
    pub src: usize,
    pub port: String,
}

/// One node of the merged DAG.
#[derive(Debug, Clone)]
pub struct MergedNode {
    /// The plan whose stage object runs (the first plan that has the node) and its index there.
    pub plan: usize,
    pub node: usize,
    pub inputs: BTreeMap<String, Vec<MergedEdge>>,
    /// Every (plan, node index) this node stands for, plans ascending.
    pub users: Vec<(usize, usize)>,
}

/// How to merge.
#[derive(Debug, Clone, Copy, Default)]
pub struct MergeOptions {
    /// Drop nodes that have no output ports (file writers).
    pub prune_sinks: bool,
}

/// Several plans merged by node identity (see the module doc).
#[derive(Debug)]
pub struct MergedPlan<'a> {
    pub plans: Vec<&'a Plan>,
    /// In a topological order: every node comes after its inputs.
    pub nodes: Vec<MergedNode>,
    /// `map[p][i]`: the merged node standing for node `i` of plan `p` (`None`: pruned).
    pub map: Vec<Vec<Option<usize>>>,
}

/// What makes two nodes the same node.
#[derive(PartialEq, Eq, Hash)]
struct Signature {
    stage: String,
    params: String,
    inputs: Vec<(String, Vec<MergedEdge>)>,
    /// Set for nodes that must not be shared (writers): their plan.
    owner: Option<usize>,
}

impl<'a> MergedPlan<'a> {
    /// Merge `plans` (see the module doc).
    pub fn new(plans: &[&'a Plan], opts: MergeOptions) -> Self {
        let mut nodes: Vec<MergedNode> = Vec::new();
        let mut index: HashMap<Signature, usize> = HashMap::new();
        let mut map = Vec::with_capacity(plans.len());
        for (p, plan) in plans.iter().enumerate() {
            let mut m: Vec<Option<usize>> = vec![None; plan.nodes.len()];
            for &i in &plan.order {
                let node = &plan.nodes[i];
                let sink = node.outputs.is_empty();
                if sink && opts.prune_sinks {
                    continue;
                }
                let mut inputs: BTreeMap<String, Vec<MergedEdge>> = BTreeMap::new();
                let mut complete = true;
                for (port, edges) in &node.inputs {
                    let mut v = Vec::with_capacity(edges.len());
                    for e in edges {
                        match m[e.src] {
                            Some(src) => v.push(MergedEdge {
                                src,
                                port: e.src_port.clone(),
                            }),
                            // upstream pruned (only sinks are, and they have no outputs)
                            None => complete = false,
                        }
                    }
                    inputs.insert(port.clone(), v);
                }
                if !complete {
                    continue;
                }
                let sig = Signature {
                    stage: node.stage.stage_name().to_string(),
                    params: node.stage.params_json().to_string(),
                    inputs: inputs.iter().map(|(k, v)| (k.clone(), v.clone())).collect(),
                    owner: sink.then_some(p),
                };
                let k = *index.entry(sig).or_insert_with(|| {
                    nodes.push(MergedNode {
                        plan: p,
                        node: i,
                        inputs,
                        users: Vec::new(),
                    });
                    nodes.len() - 1
                });
                nodes[k].users.push((p, i));
                m[i] = Some(k);
            }
            map.push(m);
        }
        Self {
            plans: plans.to_vec(),
            nodes,
            map,
        }
    }

    /// One plan as a merged plan of one, node for node (nothing merged within the plan), in
    /// its topological order: what [`crate::run::execute`] runs.
    pub fn single(plan: &'a Plan) -> Self {
        let mut map: Vec<Option<usize>> = vec![None; plan.nodes.len()];
        let mut nodes = Vec::with_capacity(plan.nodes.len());
        for (k, &i) in plan.order.iter().enumerate() {
            let inputs = plan.nodes[i]
                .inputs
                .iter()
                .map(|(port, edges)| {
                    let edges = edges
                        .iter()
                        .map(|e| MergedEdge {
                            src: map[e.src].expect("the order puts inputs first"),
                            port: e.src_port.clone(),
                        })
                        .collect();
                    (port.clone(), edges)
                })
                .collect();
            nodes.push(MergedNode {
                plan: 0,
                node: i,
                inputs,
                users: vec![(0, i)],
            });
            map[i] = Some(k);
        }
        Self {
            plans: vec![plan],
            nodes,
            map: vec![map],
        }
    }

    /// Node runs if every plan ran on its own.
    pub fn separate_runs(&self) -> usize {
        self.nodes.iter().map(|n| n.users.len()).sum()
    }

    /// Node runs saved by sharing: `separate_runs() - nodes.len()`.
    pub fn shared_runs(&self) -> usize {
        self.separate_runs() - self.nodes.len()
    }

    /// Whether plan `p`'s node `i` is shared with another plan.
    pub fn is_shared(&self, p: usize, i: usize) -> bool {
        self.map[p][i].is_some_and(|k| self.nodes[k].users.len() > 1)
    }

    /// For each merged node, the merged nodes that consume its outputs.
    pub fn consumers(&self) -> Vec<Vec<usize>> {
        let mut c = vec![Vec::new(); self.nodes.len()];
        for (k, n) in self.nodes.iter().enumerate() {
            for e in n.inputs.values().flatten() {
                if !c[e.src].contains(&k) {
                    c[e.src].push(k);
                }
            }
        }
        c
    }
}

#[cfg(test)]
mod tests {
    use std::path::Path;

    use super::*;
    use crate::graph::{LoadedGraph, Overrides};
    use crate::registry::Registry;

    const BASE: &str = r#"Graph(name: "g", nodes: [
        Node(id: "src", stage: TestSource(n: 5)),
        Node(id: "early", stage: TestScale(factor: 2.0), inputs: {"cloud": "src"}),
        Node(id: "mid", stage: TestScale(factor: 3.0), inputs: {"cloud": "early"}),
        Node(id: "late", stage: TestScale(factor: 4.0), inputs: {"cloud": "mid"}),
        Node(id: "write", stage: TestWrite(path: "n.txt"), inputs: {"cloud": "late"}),
    ])"#;

    fn plan_with(text: &str, sets: &[&str]) -> Plan {
        let mut g = LoadedGraph::from_text(text, Path::new("t.ron")).unwrap();
        let mut o = Overrides::default();
        for s in sets {
            o.set.push(Overrides::parse_set(s).unwrap());
        }
        g.apply(&o).unwrap();
        Plan::build(&g, &Registry::builtin()).unwrap()
    }

    fn ids(m: &MergedPlan, p: usize) -> Vec<String> {
        let plan = m.plans[p];
        plan.order
            .iter()
            .filter(|&&i| m.is_shared(p, i))
            .map(|&i| plan.nodes[i].id.clone())
            .collect()
    }

    #[test]
    fn plans_differing_in_a_late_node_share_everything_upstream() {
        let a = plan_with(BASE, &[]);
        let b = plan_with(BASE, &["late.factor=5.0"]);
        let m = MergedPlan::new(&[&a, &b], MergeOptions::default());
        assert_eq!(ids(&m, 0), ["src", "early", "mid"]);
        assert_eq!(ids(&m, 1), ["src", "early", "mid"]);
        // src, early, mid once; late, write per plan
        assert_eq!(m.nodes.len(), 3 + 2 * 2);
        assert_eq!(m.separate_runs(), 10);
        assert_eq!(m.shared_runs(), 3);
        // the merged order is topological
        for (k, n) in m.nodes.iter().enumerate() {
            assert!(n.inputs.values().flatten().all(|e| e.src < k));
        }
    }

    #[test]
    fn a_change_upstream_unshares_everything_below_it() {
        let a = plan_with(BASE, &[]);
        let b = plan_with(BASE, &["early.factor=2.5"]);
        let m = MergedPlan::new(&[&a, &b], MergeOptions::default());
        assert_eq!(ids(&m, 0), ["src"]);
        assert_eq!(m.shared_runs(), 1);
        // different source: nothing shared
        let c = plan_with(BASE, &["src.n=6"]);
        let m = MergedPlan::new(&[&a, &c], MergeOptions::default());
        assert_eq!(m.shared_runs(), 0);
    }

    #[test]
    fn identical_plans_share_all_but_their_writers() {
        let a = plan_with(BASE, &[]);
        let b = plan_with(BASE, &[]);
        let m = MergedPlan::new(&[&a, &b], MergeOptions::default());
        assert_eq!(ids(&m, 0), ["src", "early", "mid", "late"]);
        assert_eq!(m.nodes.len(), 4 + 2, "one writer per plan");
        let pruned = MergedPlan::new(&[&a, &b], MergeOptions { prune_sinks: true });
        assert_eq!(pruned.nodes.len(), 4);
        assert!(pruned.map[0][a.index_of("write").unwrap()].is_none());
        // a sink with outputs (TestSink's metrics) is an ordinary node: shared and kept
        let with_metrics = BASE.replace(
            r#"TestWrite(path: "n.txt"), inputs: {"cloud": "late"}"#,
            r#"TestSink(path: "n.txt"), inputs: {"clouds": ["late"]}"#,
        );
        let (c, d) = (plan_with(&with_metrics, &[]), plan_with(&with_metrics, &[]));
        let m = MergedPlan::new(&[&c, &d], MergeOptions { prune_sinks: true });
        assert_eq!(m.nodes.len(), 5);
        assert!(m.is_shared(1, d.index_of("write").unwrap()));
    }

    #[test]
    fn renamed_nodes_still_share_and_three_plans_share_pairwise() {
        let renamed = BASE.replace("\"early\"", "\"first\"");
        let a = plan_with(BASE, &[]);
        let b = plan_with(&renamed, &["late.factor=5.0"]);
        let c = plan_with(BASE, &["mid.factor=1.0"]);
        let m = MergedPlan::new(&[&a, &b, &c], MergeOptions::default());
        assert_eq!(ids(&m, 1), ["src", "first", "mid"]);
        assert_eq!(ids(&m, 2), ["src", "early"]);
        // src + early (shared by 3), mid (a, b), late a, late b, mid c, late c, 3 writers
        assert_eq!(m.nodes.len(), 2 + 1 + 2 + 2 + 3);
        assert_eq!(m.separate_runs(), 15);
        let k = m.map[0][a.index_of("early").unwrap()].unwrap();
        assert_eq!(m.nodes[k].users.len(), 3);
    }
}
