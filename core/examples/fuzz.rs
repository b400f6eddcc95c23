//! Long fuzzing runs over the readers, the graph loader and the plugin metadata checks:
//! `cargo run --release -p seamflow-core --example fuzz -- --minutes 30 [--out fuzz-out]
//! [--seed N] [--max-line BYTES]`.
//!
//! The same harness as `tests/fuzz.rs` (seeds, mutations, checks), driven by a seeded
//! generator: each case stacks 1–8 random mutations on a seed (or on an earlier case that
//! was still accepted, so mutations compound). Before each case the input is written to
//! `OUT/current.<ext>`, so an abort (which no handler can catch) leaves it behind; a panic or
//! another finding is saved as `OUT/<kind>-<n>.<ext>` with a `.txt` beside it; a case that
//! runs over 10 s is saved as `hang-*` and ends the run. The summary line gives cases,
//! cases per second and findings.

#[path = "../tests/harness/mod.rs"]
mod harness;

use std::path::PathBuf;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use harness::{Rng, Target, apply, check, seeds};

struct Args {
    minutes: f64,
    out: PathBuf,
    seed: u64,
    max_line: usize,
}

fn args() -> Result<Args, String> {
    let mut a = Args {
        minutes: 1.0,
        out: PathBuf::from("fuzz-out"),
        seed: 1,
        max_line: 1 << 20,
    };
    let mut it = std::env::args().skip(1);
    while let Some(k) = it.next() {
        let mut v = || it.next().ok_or(format!("{k} needs a value"));
        match k.as_str() {
            "--minutes" => a.minutes = v()?.parse().map_err(|e| format!("--minutes: {e}"))?,
            "--out" => a.out = PathBuf::from(v()?),
            "--seed" => a.seed = v()?.parse().map_err(|e| format!("--seed: {e}"))?,
            "--max-line" => a.max_line = v()?.parse().map_err(|e| format!("--max-line: {e}"))?,
            _ => {
                return Err(format!(
                    "unknown argument `{k}` (--minutes N --out DIR --seed N --max-line BYTES)"
                ));
            }
        }
    }
    Ok(a)
}

fn main() {
    let a = match args() {
        Ok(a) => a,
        Err(e) => {
            eprintln!("error: {e}");
            std::process::exit(2);
        }
    };
    harness::init();
    std::fs::create_dir_all(&a.out).expect("cannot create the output folder");
    // Panics are findings, caught and saved; keep the default hook from printing each one.
    std::panic::set_hook(Box::new(|_| {}));

    let started = Instant::now();
    let deadline = Duration::from_secs_f64(a.minutes * 60.0);
    let case_start = Arc::new(AtomicU64::new(0)); // ms since start; 0 = idle
    let current: Arc<Mutex<(Target, Vec<u8>)>> = Arc::new(Mutex::new((Target::Ply, Vec::new())));
    {
        // Watchdog: a case over 10 s is a hang; save it and stop.
        let (case_start, current, out) = (case_start.clone(), current.clone(), a.out.clone());
        std::thread::spawn(move || {
            loop {
                std::thread::sleep(Duration::from_millis(500));
                let s = case_start.load(Ordering::Relaxed);
                let now = started.elapsed().as_millis() as u64;
                if s != 0 && now.saturating_sub(s) > 10_000 {
                    let (t, d) = current
                        .lock()
                        .map(|g| g.clone())
                        .unwrap_or((Target::Ply, vec![]));
                    let p = out.join(format!("hang-{now}.{}", t.name()));
                    let _ = std::fs::write(&p, d);
                    eprintln!("hang: a case ran over 10 s; saved {}", p.display());
                    std::process::exit(3);
                }
            }
        });
    }

    let seeds = seeds();
    let mut corpus: Vec<(Target, Vec<u8>)> =
        seeds.iter().map(|(t, _, d)| (*t, d.clone())).collect();
    let mut rng = Rng::new(a.seed);
    let (mut cases, mut findings) = (0u64, 0u64);
    let mut by_target: std::collections::BTreeMap<&str, u64> = Default::default();
    while started.elapsed() < deadline {
        let (t, mut data) = corpus[rng.below(corpus.len())].clone();
        for _ in 0..1 + rng.below(8) {
            apply(&rng.op(a.max_line), &mut data);
        }
        let ext = t.name();
        let cur = a.out.join(format!("current.{ext}"));
        let _ = std::fs::write(&cur, &data);
        if let Ok(mut g) = current.lock() {
            *g = (t, data.clone());
        }
        case_start.store(
            started.elapsed().as_millis().max(1) as u64,
            Ordering::Relaxed,
        );
        let r = check(t, &data);
        case_start.store(0, Ordering::Relaxed);
        let _ = std::fs::remove_file(&cur);
        cases += 1;
        *by_target.entry(ext).or_default() += 1;
        match r {
            Ok(()) => {
                // Keep some survivors to mutate further (bounded corpus, small inputs).
                if data.len() < 1 << 16 && rng.below(16) == 0 {
                    if corpus.len() < 4096 {
                        corpus.push((t, data));
                    } else {
                        let i = seeds.len() + rng.below(corpus.len() - seeds.len());
                        corpus[i] = (t, data);
                    }
                }
            }
            Err(f) => {
                findings += 1;
                let p = a.out.join(format!("{}-{findings}.{ext}", f.kind));
                let _ = std::fs::write(&p, &data);
                let _ = std::fs::write(p.with_extension(format!("{ext}.txt")), &f.detail);
                eprintln!(
                    "finding {findings}: {} ({}): {}",
                    f.kind,
                    p.display(),
                    f.detail
                );
            }
        }
    }
    let secs = started.elapsed().as_secs_f64();
    println!(
        "{cases} cases in {:.1} min ({:.0}/s), {findings} findings; per target: {}",
        secs / 60.0,
        cases as f64 / secs,
        by_target
            .iter()
            .map(|(k, v)| format!("{k} {v}"))
            .collect::<Vec<_>>()
            .join(", ")
    );
    if findings > 0 {
        std::process::exit(1);
    }
}
