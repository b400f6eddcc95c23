//! Every shipped graph file parses, resolves its variants and plans against the built-in
//! stages: a typo or a renamed port in `graphs/` fails here, not in a user's hands.

use seamflow_tests::{graphs_dir, plan_file};

#[test]
fn every_shipped_graph_plans() {
    let mut n = 0;
    for entry in std::fs::read_dir(graphs_dir()).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_some_and(|e| e == "ron") {
            let vars = [
                ("input", "scan.ply"),
                ("truth", "truth.csv"),
                ("out", "out"),
            ];
            if let Err(e) = plan_file(&path, &vars) {
                panic!("{}: {e}", path.display());
            }
            n += 1;
        }
    }
    assert!(n >= 3, "only {n} graphs found");
}

#[test]
fn effective_graphs_of_shipped_graphs_round_trip() {
    for name in ["preprocess.ron", "stitch.ron"] {
        let p = plan_file(&graphs_dir().join(name), &[("input", "scan.ply")]).unwrap();
        let text = p.effective.to_ron();
        let g =
            seamflow_core::graph::LoadedGraph::from_text(&text, std::path::Path::new("eff.ron"))
                .unwrap();
        let q =
            seamflow_core::graph::Plan::build(&g, &seamflow_core::registry::Registry::builtin())
                .unwrap();
        assert_eq!(p.node_keys(), q.node_keys(), "{name}");
    }
}
