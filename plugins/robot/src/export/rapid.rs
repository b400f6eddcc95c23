//! ABB RAPID (`.mod`, RobotWare 6 / IRC5; RobotWare 7 / OmniCore reads the same syntax).
//!
//! Targets are `robtarget [[x, y, z], [q1, q2, q3, q4], [cf1, cf4, cf6, cfx], [9E9, …]]`:
//! mm, the orientation as a unit quaternion scalar first (signs continuous along the path),
//! the configuration from IK when given. Without IK the `conf` parameter is written and
//! `ConfL \Off` / `ConfJ \Off` let the controller take the configuration nearest its current
//! one instead of stopping on a mismatch. Moves are `MoveL` / `MoveJ` with local
//! `speeddata` / `zonedata`, the `tooldata` and `wobjdata`; the weld moves' instructions are
//! templates, so `ArcLStart` / `ArcL` / `ArcLEnd` (Arc option) replace `MoveL` where wanted.

use std::fmt::Write as _;

use super::ExportError;
use super::program::{MoveKind, Program};
use super::rotation::quaternion_wxyz;
use super::stage::{Context, Exporter, ProgramFile, fixed, header};

const DEFAULT_MOVE: &str = "MoveL {target}, {speed}, {zone}, {tool}\\WObj:={wobj};";

export_stage! {
    /// Write the trajectory as an ABB RAPID module (IRC5 RobotWare 6): robtargets in mm with
    /// scalar-first unit quaternions, `MoveJ` to the approach pose, `MoveL` down to the seam,
    /// arc-on lines, weld moves (templates: `ArcLStart`/`ArcL`/`ArcLEnd` for the Arc option),
    /// arc-off lines, `MoveL` retract.
    pub struct WriteRapid {
        /// Zone radius between weld moves (reduced where the poses are closer); the last
        /// weld pose is `fine`.
        blend: f64 = 0.4, unit "mm",
        /// The tooldata the moves use: declared here (PERS) when `tool` is given, else it
        /// must exist on the controller.
        tool_name: String = "tWeldGun", unit "",
        /// Load of a declared tool: mass (kg) and centre of gravity x y z (mm, flange frame).
        tool_load: Vec<f64> = Vec::new(), unit "kg, mm",
        /// The work object the targets are written in (`base` maps our frame into it).
        wobj: String = "wobj0", unit "",
        /// Configuration [cf1, cf4, cf6, cfx] written when no IK is given.
        conf: Vec<i32> = vec![0, 0, 0, 0], unit "",
        /// Instruction to the seam's start; {target} {speed} {zone} {tool} {wobj}.
        start_move: String = DEFAULT_MOVE, unit "",
        /// Instruction of each weld move (e.g. "ArcL {target}, {speed}, seam1, weld1, {zone}, {tool}\\WObj:={wobj};").
        weld_move: String = DEFAULT_MOVE, unit "",
        /// Instruction of the last weld move (e.g. ArcLEnd ...).
        end_move: String = DEFAULT_MOVE, unit "",
    }
}

/// `[x,y,z],[q1,q2,q3,q4]`: mm to 0.1 µm, the quaternion to 1e-9.
fn pose_fields(p: &nalgebra::Isometry3<f64>, q: &[f64; 4]) -> String {
    let v = p.translation.vector;
    format!(
        "[{},{},{}],[{},{},{},{}]",
        fixed(v.x, 4),
        fixed(v.y, 4),
        fixed(v.z, 4),
        fixed(q[0], 9),
        fixed(q[1], 9),
        fixed(q[2], 9),
        fixed(q[3], 9)
    )
}

fn fill(template: &str, target: &str, speed: &str, zone: &str, tool: &str, wobj: &str) -> String {
    template
        .replace("{target}", target)
        .replace("{speed}", speed)
        .replace("{zone}", zone)
        .replace("{tool}", tool)
        .replace("{wobj}", wobj)
}

impl Exporter for WriteRapid {
    const EXT: &'static str = "mod";
    /// RAPID identifiers have at most 32 characters; the module is NAME_mod.
    const MAX_NAME: usize = 28;

    fn blend(&self) -> f64 {
        self.blend
    }

    fn check(&self) -> Result<(), String> {
        super::program::check_identifier("tool_name", &self.tool_name, 32)?;
        super::program::check_identifier("wobj", &self.wobj, 32)?;
        if self.conf.len() != 4 {
            return Err(format!(
                "conf needs 4 values [cf1, cf4, cf6, cfx], got {}",
                self.conf.len()
            ));
        }
        if !self.tool.is_empty() {
            let l = &self.tool_load;
            if l.len() != 4 || !(l[0].is_finite() && l[0] > 0.0) || l.iter().any(|v| !v.is_finite())
            {
                return Err(
                    "a declared tool needs tool_load: [mass kg > 0, cog x, y, z mm]".into(),
                );
            }
        }
        for (what, t) in [
            ("start_move", &self.start_move),
            ("weld_move", &self.weld_move),
            ("end_move", &self.end_move),
        ] {
            if !t.contains("{target}") || !t.trim_end().ends_with(';') {
                return Err(format!(
                    "{what} `{t}` must contain {{target}} and end with `;`"
                ));
            }
        }
        Ok(())
    }

    fn render(&self, p: &Program, ctx: &Context) -> Result<Vec<ProgramFile>, ExportError> {
        let s = &ctx.shared;
        let config = if p.configured {
            "from IK (cf1, cf4, cf6 = quadrants of axes 1, 4, 6; cfx from the arm's branch); ConfL/ConfJ \\On"
        } else {
            "not derived from IK: conf parameter written, ConfL \\Off and ConfJ \\Off"
        };
        let mut out = String::new();
        let _ = writeln!(out, "MODULE {}_mod", s.name);
        for l in header(ctx, p, "ABB RAPID, IRC5 RobotWare 6.x", config) {
            let _ = writeln!(out, "    ! {l}");
        }
        let _ = writeln!(
            out,
            "    ! units: mm, quaternion [q1 q2 q3 q4] scalar first, speeds mm/s"
        );
        if let Some(t) = &ctx.tool {
            let l = &self.tool_load;
            let _ = writeln!(
                out,
                "    PERS tooldata {} := [TRUE,[{}],[{},[{},{},{}],[1,0,0,0],0,0,0]];",
                self.tool_name,
                pose_fields(t, &quaternion_wxyz(&t.rotation, None)),
                l[0],
                l[1],
                l[2],
                l[3]
            );
        }
        // speeddata [v_tcp mm/s, v_ori deg/s, v_leax mm/s, v_reax deg/s]: the ori/ext values of
        // the predefined v10..v1000
        for (n, v) in [("vWeld", s.speed), ("vTravel", s.travel_speed)] {
            let _ = writeln!(
                out,
                "    LOCAL CONST speeddata {n} := [{},500,5000,1000];",
                fixed(v, 3)
            );
        }
        // zonedata [finep, pzone_tcp, pzone_ori, pzone_eax, zone_ori, zone_leax, zone_reax]:
        // the predefined z10 scaled to the radius
        let r = self.blend;
        let _ = writeln!(
            out,
            "    LOCAL CONST zonedata zWeld := [FALSE,{},{},{},{},{},{}];",
            fixed(r, 3),
            fixed(1.5 * r, 3),
            fixed(1.5 * r, 3),
            fixed(0.15 * r, 4),
            fixed(1.5 * r, 3),
            fixed(0.15 * r, 4)
        );
        let mut prev_q: Option<[f64; 4]> = None;
        let names: Vec<String> = (0..p.targets.len()).map(|i| format!("p{i}")).collect();
        for (t, name) in p.targets.iter().zip(&names) {
            let q = quaternion_wxyz(&t.pose.rotation, prev_q.as_ref());
            prev_q = Some(q);
            let cf = t
                .config
                .map(|c| c.abb())
                .unwrap_or_else(|| [self.conf[0], self.conf[1], self.conf[2], self.conf[3]]);
            let _ = writeln!(
                out,
                "    LOCAL CONST robtarget {name} := [{},[{},{},{},{}],[9E9,9E9,9E9,9E9,9E9,9E9]];",
                pose_fields(&t.pose, &q),
                cf[0],
                cf[1],
                cf[2],
                cf[3]
            );
        }
        let _ = writeln!(out, "    PROC {}()", s.name);
        let onoff = if p.configured { "On" } else { "Off" };
        let _ = writeln!(out, "        ConfJ \\{onoff};");
        let _ = writeln!(out, "        ConfL \\{onoff};");
        let tool = &self.tool_name;
        let wobj = &self.wobj;
        for (i, (t, name)) in p.targets.iter().zip(&names).enumerate() {
            if let Some(note) = p.observed_note(i) {
                let _ = writeln!(out, "        ! {note}");
            }
            let zone = if t.blend > 0.0 { "zWeld" } else { "fine" };
            let line = match t.kind {
                MoveKind::Joint => format!("MoveJ {name}, vTravel, fine, {tool}\\WObj:={wobj};"),
                MoveKind::Travel if p.is_arc_start(i) => {
                    fill(&self.start_move, name, "vTravel", "fine", tool, wobj)
                }
                MoveKind::Travel => format!("MoveL {name}, vTravel, fine, {tool}\\WObj:={wobj};"),
                MoveKind::Weld if p.is_arc_end(i) => {
                    fill(&self.end_move, name, "vWeld", zone, tool, wobj)
                }
                MoveKind::Weld => fill(&self.weld_move, name, "vWeld", zone, tool, wobj),
            };
            let _ = writeln!(out, "        {line}");
            for l in ctx.lines_after(p, i) {
                let _ = writeln!(out, "        {l}");
            }
        }
        let _ = writeln!(out, "    ENDPROC");
        let _ = writeln!(out, "ENDMODULE");
        Ok(vec![ProgramFile {
            file_name: format!("{}.{}", s.name, Self::EXT),
            text: out,
        }])
    }
}
