//! Fanuc TP program as ASCII `.ls` (R-30iB / R-30iB Plus; load with the ASCII Upload option
//! or compile with MakeTP).
//!
//! Positions are `P[n]{ GP1: UF, UT, CONFIG, X Y Z mm, W P R deg }` with
//! `R = Rz(R)·Ry(P)·Rx(W)` ([`zyx_euler`]), moves `J P[n] …% FINE`, `L P[n] … mm/sec CNTn`.
//! CONFIG comes from IK when given, else the `config` parameter. Fanuc's CNT is a rounding
//! percentage (0–100), not a distance, so this writer takes `cnt` instead of a blend radius.
//! Programs are split at `max_moves` weld moves per program, the main program `CALL`ing the
//! parts: a TP program holds its positions in controller memory, and editing on the pendant
//! and loading slow down badly with thousands of positions. Comment lines are at most 32
//! characters (the pendant's limit), so the header is wrapped.

use std::fmt::Write as _;

use super::ExportError;
use super::program::{MoveKind, Program, Target};
use super::rotation::zyx_euler;
use super::stage::{Context, Exporter, ProgramFile, fixed, header};

export_stage! {
    /// Write the trajectory as a Fanuc TP program in ASCII (.ls, R-30iB): P[n] positions (mm,
    /// W P R deg = Rx·Ry·Rz order, R = Rz(R)·Ry(P)·Rx(W)), `J` to the approach, `L` down,
    /// arc-on lines, `L … mm/sec CNTn` weld moves, arc-off lines, `L` retract; split into
    /// called programs of at most `max_moves` weld moves.
    pub struct WriteFanucLs {
        /// User frame (UF) the targets are written in (`base` maps our frame into it).
        uf: u32 = 0, unit "",
        /// Tool frame (UT): its TCP must be the torch's (`tool` is only noted in the header).
        ut: u32 = 1, unit "",
        /// CONFIG written when no IK is given.
        config: String = "N U T, 0, 0, 0", unit "",
        /// CNT rounding of the weld moves (0–100; the last weld move is FINE).
        cnt: u32 = 50, unit "%",
        /// Joint speed of the approach move.
        joint_percent: u32 = 20, unit "%",
        /// Most weld moves in one program before it is split.
        max_moves: usize = 1000, unit "",
    }
}

/// Fanuc program names: 36 characters on R-30iB; parts add `_NNNN`.
const FANUC_NAME: usize = 36;

/// Wrap header text into comment lines of at most 32 characters.
fn comment_lines(text: &[String]) -> Vec<String> {
    let mut out = Vec::new();
    for t in text {
        let mut line = String::new();
        for word in t.split_whitespace() {
            // a lone word longer than a line is cut
            let word: String = word.chars().take(32).collect();
            if !line.is_empty() && line.chars().count() + 1 + word.chars().count() > 32 {
                out.push(std::mem::take(&mut line));
            }
            if !line.is_empty() {
                line.push(' ');
            }
            line.push_str(&word);
        }
        if !line.is_empty() {
            out.push(line);
        }
    }
    // TP comments cannot hold `;`
    out.into_iter().map(|l| l.replace(';', ",")).collect()
}

struct Ls {
    name: String,
    main: Vec<String>,
    pos: String,
}

impl Ls {
    fn file(&self, comment: &str) -> ProgramFile {
        let mut s = String::new();
        let _ = writeln!(s, "/PROG  {}", self.name);
        s.push_str("/ATTR\nOWNER\t\t= MNEDITOR;\n");
        let _ = writeln!(s, "COMMENT\t\t= \"{comment}\";");
        s.push_str("PROG_SIZE\t= 0;\nFILE_NAME\t= ;\nVERSION\t\t= 0;\n");
        let _ = writeln!(s, "LINE_COUNT\t= {};", self.main.len());
        s.push_str(
            "MEMORY_SIZE\t= 0;\nPROTECT\t\t= READ_WRITE;\nTCD:  STACK_SIZE\t= 0,\n      TASK_PRIORITY\t= 50,\n      TIME_SLICE\t= 0,\n      BUSY_LAMP_OFF\t= 0,\n      ABORT_REQUEST\t= 0,\n      PAUSE_REQUEST\t= 0;\nDEFAULT_GROUP\t= 1,*,*,*,*;\nCONTROL_CODE\t= 00000000 00000000;\n/MN\n",
        );
        for (i, l) in self.main.iter().enumerate() {
            let _ = writeln!(s, "{:>4}:{l} ;", i + 1);
        }
        s.push_str("/POS\n");
        s.push_str(&self.pos);
        s.push_str("/END\n");
        ProgramFile {
            file_name: format!("{}.ls", self.name),
            text: s,
        }
    }
}

impl Exporter for WriteFanucLs {
    const EXT: &'static str = "ls";
    const MAX_NAME: usize = FANUC_NAME - 5;
    const NAME_IS_FILE: bool = true;

    fn blend(&self) -> f64 {
        0.0
    }

    fn check(&self) -> Result<(), String> {
        for (what, v) in [("speed", self.speed), ("travel_speed", self.travel_speed)] {
            if v.fract() != 0.0 {
                return Err(format!(
                    "{what} {v} mm/s: Fanuc linear speeds are whole mm/sec"
                ));
            }
        }
        if self.cnt > 100 || self.joint_percent == 0 || self.joint_percent > 100 {
            return Err("cnt must be 0–100 and joint_percent 1–100".into());
        }
        if self.max_moves == 0 {
            return Err("max_moves must be ≥ 1".into());
        }
        let parts: Vec<&str> = self.config.split(',').map(str::trim).collect();
        let flags: Vec<&str> = parts
            .first()
            .map(|f| f.split_whitespace().collect())
            .unwrap_or_default();
        let ok = parts.len() == 4
            && parts[1..].iter().all(|p| p.parse::<i32>().is_ok())
            && flags.len() == 3
            && matches!(flags[0], "N" | "F")
            && matches!(flags[1], "U" | "D")
            && matches!(flags[2], "T" | "B");
        if !ok {
            return Err(format!(
                "config `{}`: expected 'N|F U|D T|B, t1, t4, t6' (e.g. \"N U T, 0, 0, 0\")",
                self.config
            ));
        }
        Ok(())
    }

    fn render(&self, p: &Program, ctx: &Context) -> Result<Vec<ProgramFile>, ExportError> {
        let s = &ctx.shared;
        let name = s.name.to_ascii_uppercase();
        let config = if p.configured {
            "from IK (F when J5 > 0; turns of J1, J4, J6)".to_string()
        } else {
            format!("not derived from IK: '{}' from the parameters", self.config)
        };
        let mut head = header(
            ctx,
            p,
            "Fanuc R-30iB TP, ASCII .ls (MakeTP / ASCII Upload)",
            &config,
        );
        head.push(format!(
            "UF {} UT {}; X Y Z mm, W P R deg, R = Rz(R)*Ry(P)*Rx(W)",
            self.uf, self.ut
        ));
        let position = |n: usize, t: &Target| {
            let v = t.pose.translation.vector;
            let (r, pp, w) = zyx_euler(&t.pose.rotation);
            let cfg = t
                .config
                .map(|c| c.fanuc())
                .unwrap_or_else(|| self.config.clone());
            format!(
                "P[{n}]{{\n   GP1:\n\tUF : {}, UT : {},\t\tCONFIG : '{cfg}',\n\tX = {:>10}  mm,\tY = {:>10}  mm,\tZ = {:>10}  mm,\n\tW = {:>10} deg,\tP = {:>10} deg,\tR = {:>10} deg\n}};\n",
                self.uf,
                self.ut,
                fixed(v.x, 3),
                fixed(v.y, 3),
                fixed(v.z, 3),
                fixed(w.to_degrees(), 3),
                fixed(pp.to_degrees(), 3),
                fixed(r.to_degrees(), 3),
            )
        };
        // CNT through the seam, FINE at its last pose
        let weld_move = |n: usize, i: usize| {
            let term = if p.is_arc_end(i) {
                "FINE".to_string()
            } else {
                format!("CNT{}", self.cnt)
            };
            format!("L P[{n}] {}mm/sec {term}", s.speed)
        };
        let (split, pass_chunks) = p.weld_parts(self.max_moves);
        let total_parts: usize = pass_chunks.iter().map(Vec::len).sum();
        let mut main = Ls {
            name: name.clone(),
            main: comment_lines(&head)
                .into_iter()
                .map(|l| format!("  !{l}"))
                .collect(),
            pos: String::new(),
        };
        main.main.push(format!("  UFRAME_NUM={}", self.uf));
        main.main.push(format!("  UTOOL_NUM={}", self.ut));
        let mut parts = Vec::new();
        let mut n = 0;
        let mut pass = 0;
        for (i, t) in p.targets.iter().enumerate() {
            if t.kind == MoveKind::Weld && split {
                continue;
            }
            n += 1;
            if let Some(note) = p.observed_note(i) {
                main.main.extend(
                    comment_lines(&[note])
                        .into_iter()
                        .map(|l| format!("  !{l}")),
                );
            }
            main.pos.push_str(&position(n, t));
            let line = match t.kind {
                MoveKind::Joint => format!("J P[{n}] {}% FINE", self.joint_percent),
                MoveKind::Travel => format!("L P[{n}] {}mm/sec FINE", s.travel_speed),
                MoveKind::Weld => weld_move(n, i),
            };
            main.main.push(line);
            let starts = p.is_arc_start(i);
            if starts {
                main.main
                    .extend(ctx.arc_on.iter().map(|l| format!("  {l}")));
                let first = pass_chunks[..pass].iter().map(Vec::len).sum::<usize>();
                let mine = &pass_chunks[pass];
                pass += 1;
                for (k, chunk) in (first..).zip(mine).filter(|_| split) {
                    let mut part = Ls {
                        name: format!("{name}_{}", k + 1),
                        main: vec![format!("  !part {} of {} of {name}", k + 1, total_parts)],
                        pos: String::new(),
                    };
                    for (m, &j) in chunk.iter().enumerate() {
                        if let Some(note) = p.observed_note(j) {
                            part.main.extend(
                                comment_lines(&[note])
                                    .into_iter()
                                    .map(|l| format!("  !{l}")),
                            );
                        }
                        part.pos.push_str(&position(m + 1, &p.targets[j]));
                        part.main.push(weld_move(m + 1, j));
                    }
                    main.main.push(format!("  CALL {}", part.name));
                    parts.push(part.file("seamflow part"));
                }
            }
            // split: the last weld pose is in the last part, the arc goes out after its CALL
            if p.is_arc_end(i) || (split && starts) {
                main.main
                    .extend(ctx.arc_off.iter().map(|l| format!("  {l}")));
            }
        }
        let mut files = vec![main.file("seamflow")];
        files.extend(parts);
        Ok(files)
    }
}
