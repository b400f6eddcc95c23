//! Rendering results for people: tables with units.

use seamflow_core::run::RunReport;
use seamflow_core::stage::StageInfo;

/// Per-stage times and output sizes, then warnings and metrics.
pub fn run_summary(r: &RunReport) -> String {
    let mut s = String::new();
    let w = r.nodes.iter().map(|n| n.id.len()).max().unwrap_or(4).max(4);
    let ws = r
        .nodes
        .iter()
        .map(|n| n.stage.len())
        .max()
        .unwrap_or(5)
        .max(5);
    s.push_str(&format!(
        "{:<w$}  {:<ws$}  {:>9}  outputs\n",
        "node", "stage", "time"
    ));
    for n in &r.nodes {
        let outs: Vec<String> = n
            .outputs
            .iter()
            .map(|(k, o)| format!("{k}: {} {}", o.size, o.unit))
            .collect();
        s.push_str(&format!(
            "{:<w$}  {:<ws$}  {:>7.3} s  {}\n",
            n.id,
            n.stage,
            n.wall_s,
            outs.join(", ")
        ));
    }
    s.push_str(&format!(
        "{:<w$}  {:<ws$}  {:>7.3} s\n",
        "total", "", r.wall_s
    ));
    for n in &r.nodes {
        for (k, v) in &n.facts {
            s.push_str(&format!("node `{}`: {k} = {v}\n", n.id));
        }
    }
    for n in &r.nodes {
        for warn in &n.warnings {
            s.push_str(&format!("warning: node `{}`: {warn}\n", n.id));
        }
    }
    let metrics: Vec<String> = r
        .nodes
        .iter()
        .flat_map(|n| {
            n.metrics.values.iter().map(move |(k, m)| {
                let unit = if m.unit.is_empty() {
                    String::new()
                } else {
                    format!(" {}", m.unit)
                };
                format!("  {}.{k} = {}{unit}", n.id, fmt_num(m.value))
            })
        })
        .collect();
    if !metrics.is_empty() {
        s.push_str("metrics:\n");
        s.push_str(&metrics.join("\n"));
        s.push('\n');
    }
    s
}

/// A number with sensible precision.
pub fn fmt_num(v: f64) -> String {
    if v.fract() == 0.0 && v.abs() < 1e12 {
        format!("{v:.0}")
    } else if v.abs() >= 100.0 {
        format!("{v:.2}")
    } else {
        format!("{v:.4}")
    }
}

/// One stage in full: doc, ports, parameters with defaults and units.
pub fn stage_detail(i: &StageInfo) -> String {
    let mut s = format!("{}  ({})\n  {}\n", i.name, i.origin, i.doc);
    s.push_str("inputs:\n");
    if i.inputs.is_empty() {
        s.push_str("  (none)\n");
    }
    for p in &i.inputs {
        let mut flags = Vec::new();
        if p.many {
            flags.push("many");
        }
        if p.optional {
            flags.push("optional");
        }
        let f = if flags.is_empty() {
            String::new()
        } else {
            format!(" [{}]", flags.join(", "))
        };
        s.push_str(&format!(
            "  {:<12} {:<10}{f}  {}\n",
            p.name,
            p.ty.to_string(),
            p.doc
        ));
    }
    s.push_str("outputs:\n");
    if i.outputs.is_empty() {
        s.push_str("  (none)\n");
    }
    for p in &i.outputs {
        s.push_str(&format!(
            "  {:<12} {:<10}  {}\n",
            p.name,
            p.ty.to_string(),
            p.doc
        ));
    }
    s.push_str("parameters:\n");
    if i.params.is_empty() {
        s.push_str("  (none)\n");
    }
    for p in &i.params {
        let unit = if p.unit.is_empty() {
            String::new()
        } else {
            format!(" {}", p.unit)
        };
        let range = match &p.range {
            Some(r) => format!(", {r}{unit}"),
            None => String::new(),
        };
        s.push_str(&format!(
            "  {:<20} {:<12} = {}{unit}{range}\n      {}\n",
            p.name, p.ty, p.default, p.doc
        ));
    }
    s
}
