//! Splitting a case set over the tasks of a batch engine (Slurm job arrays, Kubernetes
//! Indexed Jobs, GNU parallel): shard `i` of `n` (1-based, as cargo-nextest's
//! `--partition count:i/n`) takes the cases whose id hashes to `i − 1` modulo `n`.
//!
//! The hash is FNV-1a 64 (Fowler–Noll–Vo, offset basis 0xcbf29ce484222325, prime
//! 0x100000001b3) of the id's UTF-8 bytes: fixed by its definition, so a case stays in its
//! shard across releases, machines and case sets — adding cases moves no other case.
//!
//! Where the shard comes from, in order: `--shard i/n`; a Slurm job array
//! (`SLURM_ARRAY_TASK_ID`, with `SLURM_ARRAY_TASK_MIN`, `SLURM_ARRAY_TASK_STEP` and
//! `SLURM_ARRAY_TASK_COUNT`: the task's position in `--array=MIN-MAX[:STEP]`); a Kubernetes
//! Indexed Job (`JOB_COMPLETION_INDEX`, 0-based, with the count from `--shard-count` or
//! [`COUNT_VAR`], which the Job's manifest sets to its `completions`: Kubernetes does not
//! put the count in the environment).

/// The variable a Kubernetes Indexed Job's manifest sets to the Job's `completions`.
pub const COUNT_VAR: &str = "SEAMFLOW_SHARD_COUNT";

/// FNV-1a 64 of `bytes` (see the module doc).
pub use crate::rng::fnv1a64;

/// Shard `index` of `count` (1-based), and where that came from.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Shard {
    pub index: usize,
    pub count: usize,
    /// E.g. `--shard 2/4` or `SLURM_ARRAY_TASK_ID=7, SLURM_ARRAY_TASK_MIN=6, ...`.
    pub source: String,
}

impl Shard {
    /// The whole case set: shard 1 of 1.
    pub fn whole() -> Self {
        Self {
            index: 1,
            count: 1,
            source: "unsharded".into(),
        }
    }

    /// `i/n` with 1 ≤ i ≤ n.
    pub fn parse(arg: &str) -> Result<Self, String> {
        let bad = || format!("--shard `{arg}`: expected I/N with 1 ≤ I ≤ N (e.g. 2/8)");
        let (i, n) = arg.split_once('/').ok_or_else(bad)?;
        let (i, n): (usize, usize) = (
            i.trim().parse().map_err(|_| bad())?,
            n.trim().parse().map_err(|_| bad())?,
        );
        if n == 0 || i == 0 || i > n {
            return Err(bad());
        }
        Ok(Self {
            index: i,
            count: n,
            source: format!("--shard {i}/{n}"),
        })
    }

    /// The shard from `flag` (`--shard`), else from the engine's variables read through `env`;
    /// `None` when neither is set (an unsharded run). `count` (`--shard-count`) gives the count
    /// for `JOB_COMPLETION_INDEX`, and must agree with Slurm's if both are set.
    pub fn resolve(
        flag: Option<&str>,
        count: Option<usize>,
        env: &dyn Fn(&str) -> Option<String>,
    ) -> Result<Option<Self>, String> {
        if count == Some(0) {
            return Err("--shard-count must be at least 1".into());
        }
        if let Some(f) = flag {
            let s = Self::parse(f)?;
            if let Some(c) = count
                && c != s.count
            {
                return Err(format!(
                    "--shard {f} and --shard-count {c} disagree on the count"
                ));
            }
            return Ok(Some(s));
        }
        let num = |name: &str| -> Result<Option<usize>, String> {
            match env(name) {
                None => Ok(None),
                Some(v) if v.trim().is_empty() => Ok(None),
                Some(v) => v
                    .trim()
                    .parse()
                    .map(Some)
                    .map_err(|_| format!("{name}=`{v}` is not a non-negative whole number")),
            }
        };
        if let Some(id) = num("SLURM_ARRAY_TASK_ID")? {
            let need = |name: &str| -> Result<usize, String> {
                num(name)?.ok_or_else(|| {
                    format!("SLURM_ARRAY_TASK_ID={id} is set but {name} is not (Slurm sets both in a job array; or pass --shard I/N)")
                })
            };
            let (min, max, total) = (
                need("SLURM_ARRAY_TASK_MIN")?,
                need("SLURM_ARRAY_TASK_MAX")?,
                need("SLURM_ARRAY_TASK_COUNT")?,
            );
            let step = num("SLURM_ARRAY_TASK_STEP")?.unwrap_or(1).max(1);
            let source = format!(
                "SLURM_ARRAY_TASK_ID={id}, SLURM_ARRAY_TASK_MIN={min}, SLURM_ARRAY_TASK_STEP={step}, SLURM_ARRAY_TASK_COUNT={total}"
            );
            // only an evenly spaced range MIN-MAX[:STEP] maps task ids onto 1..=COUNT
            if total == 0 || id < min || (id - min) % step != 0 || min + (total - 1) * step != max {
                return Err(format!(
                    "{source}: not an evenly spaced array (SLURM_ARRAY_TASK_MAX={max}); submit with --array=MIN-MAX[:STEP] or pass --shard I/N"
                ));
            }
            if let Some(c) = count
                && c != total
            {
                return Err(format!(
                    "--shard-count {c} disagrees with SLURM_ARRAY_TASK_COUNT={total}"
                ));
            }
            return Ok(Some(Self {
                index: (id - min) / step + 1,
                count: total,
                source,
            }));
        }
        if let Some(k) = num("JOB_COMPLETION_INDEX")? {
            let (n, from) = match count {
                Some(c) => (c, format!("--shard-count {c}")),
                None => match num(COUNT_VAR)? {
                    Some(c) => (c, format!("{COUNT_VAR}={c}")),
                    None => {
                        return Err(format!(
                            "JOB_COMPLETION_INDEX={k} is set (a Kubernetes Indexed Job) but the shard count is not: set {COUNT_VAR} to the Job's `completions` in its manifest, or pass --shard-count N (or --shard I/N)"
                        ));
                    }
                },
            };
            if n == 0 || k >= n {
                return Err(format!(
                    "JOB_COMPLETION_INDEX={k} is not below the shard count {n} ({from})"
                ));
            }
            return Ok(Some(Self {
                index: k + 1,
                count: n,
                source: format!("JOB_COMPLETION_INDEX={k}, {from}"),
            }));
        }
        if let Some(c) = count {
            return Err(format!(
                "--shard-count {c} needs the index from JOB_COMPLETION_INDEX or SLURM_ARRAY_TASK_ID, and neither is set (or pass --shard I/{c})"
            ));
        }
        Ok(None)
    }

    /// Whether the case with this id is in this shard.
    pub fn owns(&self, id: &str) -> bool {
        self.count <= 1 || (fnv1a64(id.as_bytes()) % self.count as u64) as usize == self.index - 1
    }

    /// The shard a case id falls in (1-based) among `count`.
    pub fn of(id: &str, count: usize) -> usize {
        (fnv1a64(id.as_bytes()) % count.max(1) as u64) as usize + 1
    }

    /// A folder name that sorts in shard order: `shard-03-of-12`.
    pub fn label(&self) -> String {
        let w = self.count.to_string().len();
        format!("shard-{:0w$}-of-{}", self.index, self.count)
    }

    /// `2/8`.
    pub fn fraction(&self) -> String {
        format!("{}/{}", self.index, self.count)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::HashMap;

    fn env(vars: &[(&str, &str)]) -> impl Fn(&str) -> Option<String> {
        let m: HashMap<String, String> = vars
            .iter()
            .map(|(k, v)| (k.to_string(), v.to_string()))
            .collect();
        move |k: &str| m.get(k).cloned()
    }

    #[test]
    fn fnv1a_matches_the_published_test_vectors() {
        // FNV-1a 64 reference values (Fowler, Noll, Vo; draft-eastlake-fnv)
        assert_eq!(fnv1a64(b""), 0xcbf29ce484222325);
        assert_eq!(fnv1a64(b"a"), 0xaf63dc4c8601ec8c);
        assert_eq!(fnv1a64(b"foobar"), 0x85944171f73967e8);
    }

    #[test]
    fn shards_partition_the_cases_and_adding_cases_moves_none() {
        let ids: Vec<String> = (0..200).map(|i| format!("case{i:03}")).collect();
        let n = 7;
        let shards: Vec<Shard> = (1..=n)
            .map(|i| Shard::parse(&format!("{i}/{n}")).unwrap())
            .collect();
        for id in &ids {
            let owners: Vec<usize> = shards
                .iter()
                .filter(|s| s.owns(id))
                .map(|s| s.index)
                .collect();
            assert_eq!(owners, [Shard::of(id, n)], "{id}");
        }
        // every shard gets a fair share (200/7 ≈ 28.6; a 3σ band of the binomial)
        for s in &shards {
            let k = ids.iter().filter(|id| s.owns(id)).count();
            assert!((14..=44).contains(&k), "shard {} has {k}", s.index);
        }
        assert_eq!(shards[2].label(), "shard-3-of-7");
        assert_eq!(Shard::parse("3/12").unwrap().label(), "shard-03-of-12");
        assert!(Shard::whole().owns("anything"));
    }

    #[test]
    fn the_flag_is_parsed_strictly() {
        assert_eq!(Shard::parse(" 2 / 8").unwrap().fraction(), "2/8");
        for bad in ["0/4", "5/4", "1/0", "2", "a/b", "-1/4"] {
            assert!(Shard::parse(bad).unwrap_err().contains("I/N"), "{bad}");
        }
    }

    #[test]
    fn slurm_arrays_map_task_ids_onto_1_to_count() {
        let e = env(&[
            ("SLURM_ARRAY_TASK_ID", "7"),
            ("SLURM_ARRAY_TASK_MIN", "3"),
            ("SLURM_ARRAY_TASK_MAX", "11"),
            ("SLURM_ARRAY_TASK_STEP", "2"),
            ("SLURM_ARRAY_TASK_COUNT", "5"),
        ]);
        let s = Shard::resolve(None, None, &e).unwrap().unwrap();
        assert_eq!((s.index, s.count), (3, 5));
        assert!(
            s.source.starts_with("SLURM_ARRAY_TASK_ID=7"),
            "{}",
            s.source
        );
        // the flag wins over the environment
        let f = Shard::resolve(Some("1/2"), None, &e).unwrap().unwrap();
        assert_eq!((f.index, f.count), (1, 2));
        // 0-based arrays, no step variable
        let e0 = env(&[
            ("SLURM_ARRAY_TASK_ID", "0"),
            ("SLURM_ARRAY_TASK_MIN", "0"),
            ("SLURM_ARRAY_TASK_MAX", "3"),
            ("SLURM_ARRAY_TASK_COUNT", "4"),
        ]);
        let s = Shard::resolve(None, None, &e0).unwrap().unwrap();
        assert_eq!((s.index, s.count), (1, 4));
        // an uneven list (--array=1,2,7) is refused with what to do instead
        let odd = env(&[
            ("SLURM_ARRAY_TASK_ID", "7"),
            ("SLURM_ARRAY_TASK_MIN", "1"),
            ("SLURM_ARRAY_TASK_MAX", "7"),
            ("SLURM_ARRAY_TASK_COUNT", "3"),
        ]);
        let err = Shard::resolve(None, None, &odd).unwrap_err();
        assert!(
            err.contains("evenly spaced") && err.contains("--shard"),
            "{err}"
        );
        let partial = env(&[("SLURM_ARRAY_TASK_ID", "2")]);
        assert!(
            Shard::resolve(None, None, &partial)
                .unwrap_err()
                .contains("SLURM_ARRAY_TASK_MIN")
        );
    }

    #[test]
    fn kubernetes_indexed_jobs_need_the_count_from_the_manifest() {
        let k = env(&[("JOB_COMPLETION_INDEX", "0")]);
        let err = Shard::resolve(None, None, &k).unwrap_err();
        assert!(
            err.contains(COUNT_VAR) && err.contains("completions") && err.contains("--shard-count"),
            "{err}"
        );
        let s = Shard::resolve(None, Some(4), &k).unwrap().unwrap();
        assert_eq!((s.index, s.count), (1, 4));
        let with = env(&[("JOB_COMPLETION_INDEX", "3"), (COUNT_VAR, "4")]);
        let s = Shard::resolve(None, None, &with).unwrap().unwrap();
        assert_eq!((s.index, s.count), (4, 4));
        assert_eq!(s.source, format!("JOB_COMPLETION_INDEX=3, {COUNT_VAR}=4"));
        let over = env(&[("JOB_COMPLETION_INDEX", "4"), (COUNT_VAR, "4")]);
        assert!(Shard::resolve(None, None, &over).is_err());
        // nothing set: unsharded; a count alone is an error
        assert_eq!(Shard::resolve(None, None, &env(&[])).unwrap(), None);
        assert!(Shard::resolve(None, Some(3), &env(&[])).is_err());
        assert!(Shard::resolve(Some("1/2"), Some(3), &env(&[])).is_err());
    }
}
