//! KUKA KRL (`.src` + `.dat`, KSS 8.x on KR C4).
//!
//! Points are `E6POS {X, Y, Z, A, B, C, S, T}` in the `.dat`: mm and degrees with
//! `R = Rz(A)·Ry(B)·Rx(C)` ([`zyx_euler`]). Moves are `PTP` to the approach, `LIN` down to the
//! seam and `LIN … C_DIS` along it with `$APO.CDIS` (mm) and `$VEL.CP` (**m/s**). Status and
//! Turn come from IK when given; else the `status` / `turn` parameters, or neither: KSS then
//! keeps the robot's current Status for the PTP and takes the Turn of the shortest axis motion
//! (LIN and CIRC ignore S and T).
//!
//! Long programs are split: at most `max_moves` weld moves per module, the main program
//! calling `NAME_1()`, `NAME_2()`, … in turn (the advance run crosses the calls, so
//! approximate positioning continues). KSS loads and links a whole module when it is selected;
//! very large `.dat` lists make selection and editing slow and are bounded by the controller's
//! program memory, for which KUKA publishes no single point count, so the default (1000) is a
//! conservative, settable bound.

use std::fmt::Write as _;

use super::ExportError;
use super::program::{MoveKind, Program, Target};
use super::rotation::zyx_euler;
use super::stage::{Context, Exporter, ProgramFile, fixed, header};

export_stage! {
    /// Write the trajectory as a KUKA KRL program (KSS 8.x): `.src` + `.dat` with E6POS points
    /// (mm, deg, A-B-C = Rz·Ry·Rx), `PTP` to the approach, `LIN` down, arc-on lines, `LIN …
    /// C_DIS` weld moves ($VEL.CP in m/s, $APO.CDIS in mm), arc-off lines, `LIN` retract; split
    /// into called modules of at most `max_moves` weld moves.
    pub struct WriteKrl {
        /// $APO.CDIS between weld moves (reduced where the poses are closer).
        blend: f64 = 0.4, unit "mm",
        /// $TOOL = TOOL_DATA[tool_no] when no `tool` is given.
        tool_no: u32 = 1, unit "",
        /// $BASE = BASE_DATA[base_no] (the frame the targets are written in); 0 = $NULLFRAME.
        base_no: u32 = 0, unit "",
        /// Status and Turn written when no IK is given; None = not written.
        status: Option<u32> = None, unit "",
        turn: Option<u32> = None, unit "",
        /// PTP speed and acceleration (BAS #VEL_PTP / #ACC_PTP).
        ptp_percent: f64 = 20.0, unit "%",
        /// Most weld moves in one module before the program is split.
        max_moves: usize = 1000, unit "",
    }
}

/// KRL names have at most 24 characters; parts add `_NNNN`.
const KRL_NAME: usize = 24;

fn e6pos(t: &Target, st: Option<(u32, u32)>) -> String {
    let v = t.pose.translation.vector;
    let (a, b, c) = zyx_euler(&t.pose.rotation);
    let mut s = format!(
        "{{X {},Y {},Z {},A {},B {},C {}",
        fixed(v.x, 4),
        fixed(v.y, 4),
        fixed(v.z, 4),
        fixed(a.to_degrees(), 5),
        fixed(b.to_degrees(), 5),
        fixed(c.to_degrees(), 5)
    );
    if let Some((s_, t_)) = st {
        let _ = write!(s, ",S {s_},T {t_}");
    }
    s.push('}');
    s
}

fn module(name: &str, body: &str, data: &str, comment: &[String]) -> [ProgramFile; 2] {
    let mut src = String::from("&ACCESS RVP\n&REL 1\n");
    let _ = writeln!(src, "DEF {name}( )");
    for l in comment {
        let _ = writeln!(src, "  ; {l}");
    }
    src.push_str(body);
    src.push_str("END\n");
    let mut dat = String::from("&ACCESS RVP\n&REL 1\n");
    let _ = writeln!(dat, "DEFDAT {name}");
    dat.push_str(data);
    dat.push_str("ENDDAT\n");
    [
        ProgramFile {
            file_name: format!("{name}.src"),
            text: src,
        },
        ProgramFile {
            file_name: format!("{name}.dat"),
            text: dat,
        },
    ]
}

impl Exporter for WriteKrl {
    const EXT: &'static str = "src";
    const MAX_NAME: usize = KRL_NAME - 5;
    const NAME_IS_FILE: bool = true;

    fn blend(&self) -> f64 {
        self.blend
    }

    fn check(&self) -> Result<(), String> {
        if !(self.ptp_percent > 0.0 && self.ptp_percent <= 100.0) {
            return Err(format!(
                "ptp_percent must be in (0, 100] (got {})",
                self.ptp_percent
            ));
        }
        if self.max_moves == 0 {
            return Err("max_moves must be ≥ 1".into());
        }
        if self.status.is_some_and(|s| s > 7) || self.turn.is_some_and(|t| t > 63) {
            return Err("status is 3 bits (0–7), turn 6 bits (0–63)".into());
        }
        if self.status.is_some() != self.turn.is_some() {
            return Err("give both status and turn, or neither".into());
        }
        Ok(())
    }

    fn render(&self, p: &Program, ctx: &Context) -> Result<Vec<ProgramFile>, ExportError> {
        let s = &ctx.shared;
        let name = &s.name;
        let default_st = self.status.zip(self.turn);
        let config = match (p.configured, default_st) {
            (true, _) => "S and T from IK".to_string(),
            (false, Some((st, tu))) => {
                format!("not derived from IK: S {st}, T {tu} from the parameters")
            }
            (false, None) => {
                "not derived from IK: S and T not written (the PTP keeps the current Status)".into()
            }
        };
        let st = |t: &Target| t.config.map(|c| c.kuka()).or(default_st);
        let point = |i: usize| format!("XP{i}");
        let (split, pass_chunks) = p.weld_parts(self.max_moves);
        let total_parts: usize = pass_chunks.iter().map(Vec::len).sum();

        let mut comment = header(ctx, p, "KUKA KRL, KR C4 with KSS 8.3 / 8.5 / 8.6", &config);
        comment.push(
            "units: X Y Z mm, A B C deg (Rz(A)*Ry(B)*Rx(C)), $VEL.CP m/s, $APO.CDIS mm".into(),
        );
        if split {
            comment.push(format!(
                "split into {} parts of at most {} weld moves ({name}_1 .. {name}_{})",
                total_parts, self.max_moves, total_parts
            ));
        }
        let mut body = String::new();
        let mut data = String::new();
        let _ = writeln!(body, "  BAS(#INITMOV, 0)");
        let _ = writeln!(body, "  BAS(#VEL_PTP, {})", fixed(self.ptp_percent, 1));
        let _ = writeln!(body, "  BAS(#ACC_PTP, {})", fixed(self.ptp_percent, 1));
        match &ctx.tool {
            Some(t) => {
                let tt = Target {
                    pose: *t,
                    kind: MoveKind::Joint,
                    blend: 0.0,
                    config: None,
                    source: 0,
                    observed: None,
                };
                let _ = writeln!(body, "  $TOOL = {}", e6pos(&tt, None));
            }
            None => {
                let _ = writeln!(body, "  $TOOL = TOOL_DATA[{}]", self.tool_no);
            }
        }
        if self.base_no == 0 {
            let _ = writeln!(body, "  $BASE = $NULLFRAME");
        } else {
            let _ = writeln!(body, "  $BASE = BASE_DATA[{}]", self.base_no);
        }
        let _ = writeln!(body, "  $IPO_MODE = #BASE");
        let _ = writeln!(body, "  $ORI_TYPE = #VAR");
        let _ = writeln!(body, "  $APO.CDIS = {}", fixed(self.blend, 3));
        let _ = writeln!(body, "  $VEL.CP = {}", fixed(s.travel_speed / 1000.0, 5));
        let weld_line = |i: usize, t: &Target| {
            let note = p
                .observed_note(i)
                .map(|n| format!("  ; {n}\n"))
                .unwrap_or_default();
            if t.blend > 0.0 {
                format!("{note}  LIN {} C_DIS\n", point(i))
            } else {
                format!("{note}  LIN {}\n", point(i))
            }
        };
        let decl =
            |i: usize, t: &Target| format!("  DECL E6POS {}={}\n", point(i), e6pos(t, st(t)));
        let mut parts = Vec::new();
        // $VEL.CP holds the weld speed from a pass's start to its retract
        let mut weld_speed = false;
        let mut pass = 0;
        for (i, t) in p.targets.iter().enumerate() {
            let is_weld = t.kind == MoveKind::Weld;
            if !(is_weld && split) {
                data.push_str(&decl(i, t));
            }
            match t.kind {
                MoveKind::Joint => {
                    if let Some(note) = p.observed_note(i) {
                        let _ = writeln!(body, "  ; {note}");
                    }
                    let _ = writeln!(body, "  PTP {}", point(i));
                }
                MoveKind::Travel => {
                    if let Some(note) = p.observed_note(i) {
                        let _ = writeln!(body, "  ; {note}");
                    }
                    if weld_speed {
                        let _ = writeln!(body, "  $VEL.CP = {}", fixed(s.travel_speed / 1000.0, 5));
                        weld_speed = false;
                    }
                    let _ = writeln!(body, "  LIN {}", point(i));
                }
                MoveKind::Weld if !split => body.push_str(&weld_line(i, t)),
                MoveKind::Weld => {}
            }
            for l in ctx.lines_after(p, i) {
                let _ = writeln!(body, "  {l}");
            }
            if p.is_arc_start(i) {
                let _ = writeln!(body, "  $VEL.CP = {}", fixed(s.speed / 1000.0, 5));
                weld_speed = true;
                let first = pass_chunks[..pass].iter().map(Vec::len).sum::<usize>();
                let mine = &pass_chunks[pass];
                pass += 1;
                if split {
                    for (k, chunk) in (first..).zip(mine) {
                        let part = format!("{name}_{}", k + 1);
                        let _ = writeln!(body, "  {part}( )");
                        let mut pb = String::new();
                        let mut pd = String::new();
                        for &j in chunk {
                            pb.push_str(&weld_line(j, &p.targets[j]));
                            pd.push_str(&decl(j, &p.targets[j]));
                        }
                        let note = vec![format!(
                            "part {} of {} of {name} (seamflow {}): weld moves {}-{}",
                            k + 1,
                            total_parts,
                            env!("CARGO_PKG_VERSION"),
                            chunk[0],
                            chunk[chunk.len() - 1]
                        )];
                        parts.extend(module(&part, &pb, &pd, &note));
                    }
                }
            }
        }
        let mut files: Vec<ProgramFile> = module(name, &body, &data, &comment).into();
        files.extend(parts);
        Ok(files)
    }
}
