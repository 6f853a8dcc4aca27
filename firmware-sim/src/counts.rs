//! The weld firmware's instruction counts (docs/firmware.md): frame by frame and row by row,
//! from its own lines where the target counts them (Cortex-M: SysTick under `-icount`) and from
//! the instruction-counting plugin's marker log (every target: QEMU user mode for AArch64 and
//! RV32, `qemu-system-arm` for Cortex-M), with the plugin's per-function profile grouped into
//! the sensor's stages. `weldstereo-sim counts` writes them as a counts file
//! (`firmware-sim/counts/<target>.txt`), which the model ([`crate::model`]) plays.

use std::fmt;
use std::ops::Range;

/// What one frame of the weld firmware took, instructions.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct FrameCount {
    /// Frame number.
    pub frame: u32,
    /// What the sensor did with it (`locking`, `survey`, `whole`, `window`, `skipped`).
    pub kind: String,
    /// Core calls the frame made: a row push each (or the skip), the frame's end and the
    /// message's encoding.
    pub calls: usize,
    /// All of the frame's.
    pub instructions: u64,
    /// The rows' pushes.
    pub rows: u64,
    /// The most one row took.
    pub row_max: u64,
    /// The frame's end (the last rows' drain, the section, the measures, the rules), or the
    /// skip.
    pub finish: u64,
    /// The message's encoding (the profile and its UART frame).
    pub encode: u64,
    /// UART bytes the frame sent (0: no message was due).
    pub sent: usize,
    /// The freeze row of the profile the frame sent, if it sent one with a freeze line.
    pub freeze: Option<u32>,
    /// The band's disparities after the frame (0 before a lock).
    pub band: u16,
    /// The raw rows the frame read (the others it skipped, as a camera interface that crops
    /// the frame to these leaves them out); `None`: every row.
    pub needed: Option<Range<usize>>,
    /// Each row push's instructions, in row order, where the marker log gave them.
    pub row_counts: Vec<u64>,
}

impl fmt::Display for FrameCount {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "frame {} kind={} calls={} instructions={} rows={} row_max={} finish={} encode={} sent={} freeze={} band={}{}",
            self.frame,
            self.kind,
            self.calls,
            self.instructions,
            self.rows,
            self.row_max,
            self.finish,
            self.encode,
            self.sent,
            self.freeze.map_or(-1, i64::from),
            self.band,
            self.needed
                .as_ref()
                .map_or(String::new(), |n| format!(" needed={}..{}", n.start, n.end)),
        )
    }
}

/// Instructions by stage over some frames, from the plugin's per-function profile.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Stages {
    /// The frames profiled.
    pub frames: Range<u32>,
    /// Rectification (`rectify::`).
    pub rectify: u64,
    /// The census transform, the costs, their validity masks and the matcher's driver
    /// (`census::`, `pipeline::`, the costs' lane forms).
    pub costs: u64,
    /// The SGM paths (`aggregate::`, the path update's lane forms).
    pub paths: u64,
    /// Selection, the left-right check, the median (`disparity::`, the selection's lane forms).
    pub select: u64,
    /// Everything else of the core (the pool, the section, the measures, the rules, lock-on,
    /// the sensor's own bookkeeping).
    pub section: u64,
    /// The message's encoding (`wire::`).
    pub encode: u64,
    /// Outside the core (`memcpy` and the like, software floating point, the program).
    pub other: u64,
}

impl Stages {
    /// Add a function's count to its stage, by the function's path.
    fn add(&mut self, name: &str, count: u64) {
        let Some(core) = name.strip_prefix("weldstereo_core::") else {
            self.other += count;
            return;
        };
        let lanes = core.strip_prefix("lanes::").unwrap_or("");
        let stage = match core.split("::").next() {
            Some("rectify") => &mut self.rectify,
            Some("census" | "pipeline") => &mut self.costs,
            Some("aggregate") => &mut self.paths,
            Some("disparity") => &mut self.select,
            Some("lanes") if lanes.contains("census") => &mut self.costs,
            Some("lanes") if lanes.contains("step") => &mut self.paths,
            Some("lanes") => &mut self.select,
            Some("wire") => &mut self.encode,
            _ => &mut self.section,
        };
        *stage += count;
    }

    /// The matcher's stages: costs, paths and selection.
    pub fn matcher(&self) -> u64 {
        self.costs + self.paths + self.select
    }

    /// All of the profiled instructions.
    pub fn total(&self) -> u64 {
        self.rectify + self.matcher() + self.section + self.encode + self.other
    }
}

/// A weld firmware run's counts: its sensor image and memory, and its frames.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Session {
    /// The sensor image's checksum (as `calib export` and the firmware print it).
    pub image: u32,
    /// Raw sensor `(width, height)`.
    pub raw: (usize, usize),
    /// The sensor's arena, bytes.
    pub arena: u64,
    /// Both remap tables, bytes.
    pub tables: u64,
    /// The frames, in order.
    pub frames: Vec<FrameCount>,
    /// The per-function profiles by stage, where the run had them: one per profiled range of
    /// frames (the window frames', and the whole frame's).
    pub stages: Vec<Stages>,
}

impl Session {
    /// The profile whose frames hold a frame of `kind`.
    pub fn stages_for(&self, kind: &str) -> Option<&Stages> {
        self.stages.iter().find(|st| {
            self.frames
                .iter()
                .any(|f| f.kind == kind && st.frames.contains(&f.frame))
        })
    }

    /// The last frame of `kind` with its rows' counts.
    pub fn last(&self, kind: &str) -> Option<&FrameCount> {
        self.frames
            .iter()
            .rev()
            .find(|f| f.kind == kind && !f.row_counts.is_empty())
    }
}

impl fmt::Display for Session {
    /// The counts file: the header, every frame's line, the rows of the last frame of each
    /// kind, and the stages.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "# The weld firmware's instructions (docs/firmware.md: firmware-sim/weld-on-qemu.sh, then weldstereo-sim counts); weldstereo-sim plays them."
        )?;
        writeln!(
            f,
            "weld image={:08x} raw={}x{} arena={} B tables={} B",
            self.image, self.raw.0, self.raw.1, self.arena, self.tables
        )?;
        for c in &self.frames {
            writeln!(f, "{c}")?;
        }
        for kind in ["locking", "survey", "whole", "window"] {
            if let Some(c) = self.last(kind) {
                let rows: Vec<String> = c.row_counts.iter().map(u64::to_string).collect();
                writeln!(f, "rows {} {}", c.frame, rows.join(" "))?;
            }
        }
        for s in &self.stages {
            writeln!(
                f,
                "stages frames={}..{} rectify={} costs={} paths={} select={} section={} encode={} other={}",
                s.frames.start,
                s.frames.end,
                s.rectify,
                s.costs,
                s.paths,
                s.select,
                s.section,
                s.encode,
                s.other
            )?;
        }
        Ok(())
    }
}

/// `key=value` words of a line into `(key, value)`.
fn pairs<'a>(words: impl Iterator<Item = &'a str>) -> impl Iterator<Item = (&'a str, &'a str)> {
    words.filter_map(|w| w.split_once('='))
}

/// The firmware's output or a counts file: the `weld` header, the `frame` lines, any `rows`
/// and `stages` lines.
///
/// ```
/// let out = "weld image=0000002a raw=64x48 arena=8 B tables=4 B\n\
///            frame 0 kind=window calls=4 instructions=34 rows=20 row_max=12 finish=10 encode=4 sent=9 refused=0 freeze=7 needed=0..2\n\
///            rows 0 8 12\n\
///            frame 1 kind=skipped calls=2 instructions=6 finish=4 encode=2\n";
/// let s = weldstereo_sim::counts::parse(out).unwrap();
/// assert_eq!((s.image, s.raw, s.arena, s.tables), (42, (64, 48), 8, 4));
/// assert_eq!((s.frames[0].rows, s.frames[0].freeze, s.frames[1].finish), (20, Some(7), 4));
/// assert_eq!(s.frames[0].row_counts, [8, 12]);
/// assert_eq!((s.frames[0].needed.clone(), s.frames[1].needed.clone()), (Some(0..2), None));
/// ```
pub fn parse(output: &str) -> Result<Session, String> {
    let mut s = Session::default();
    for (i, line) in output.lines().enumerate() {
        let bad = |what: &str| format!("line {}: {what}: {line}", i + 1);
        let mut words = line.split_whitespace();
        match words.next() {
            Some("weld") if line.contains("image=") => {
                header(&mut s, words).map_err(|e| bad(&e))?
            }
            Some("frame") => s.frames.push(frame(words).map_err(|e| bad(&e))?),
            Some("rows") => {
                let n: u32 = words
                    .next()
                    .and_then(|w| w.parse().ok())
                    .ok_or_else(|| bad("no frame number"))?;
                let counts: Result<Vec<u64>, _> = words.map(str::parse).collect();
                let counts = counts.map_err(|_| bad("a row count is not a number"))?;
                let f = s.frames.iter_mut().find(|f| f.frame == n);
                f.ok_or_else(|| bad("rows of a frame not given before"))?
                    .row_counts = counts;
            }
            Some("stages") => s.stages.push(stages(words).map_err(|e| bad(&e))?),
            _ => {}
        }
    }
    Ok(s)
}

fn header<'a>(s: &mut Session, words: impl Iterator<Item = &'a str>) -> Result<(), String> {
    for (key, value) in pairs(words) {
        match key {
            "image" => s.image = u32::from_str_radix(value, 16).map_err(|_| "image")?,
            "raw" => {
                let (w, h) = value.split_once('x').ok_or("raw")?;
                s.raw = (w.parse().map_err(|_| "raw")?, h.parse().map_err(|_| "raw")?);
            }
            "arena" => s.arena = value.parse().map_err(|_| "arena")?,
            "tables" => s.tables = value.parse().map_err(|_| "tables")?,
            _ => {}
        }
    }
    Ok(())
}

fn frame<'a>(mut words: impl Iterator<Item = &'a str>) -> Result<FrameCount, String> {
    let frame = words
        .next()
        .and_then(|w| w.parse().ok())
        .ok_or("no frame number")?;
    let mut c = FrameCount {
        frame,
        ..FrameCount::default()
    };
    for (key, value) in pairs(words) {
        let num = || value.parse::<u64>().map_err(|_| key.to_string());
        match key {
            "kind" => c.kind = value.to_string(),
            "calls" => c.calls = num()? as usize,
            "instructions" => c.instructions = num()?,
            "rows" => c.rows = num()?,
            "row_max" => c.row_max = num()?,
            "finish" => c.finish = num()?,
            "encode" => c.encode = num()?,
            "sent" => c.sent = num()? as usize,
            "freeze" => c.freeze = value.parse::<u32>().ok(),
            "band" => c.band = num()? as u16,
            "needed" => {
                let (a, b) = value.split_once("..").ok_or("needed")?;
                c.needed = Some(a.parse().map_err(|_| "needed")?..b.parse().map_err(|_| "needed")?);
            }
            _ => {}
        }
    }
    if c.calls == 0 {
        return Err("no calls=".into());
    }
    Ok(c)
}

fn stages<'a>(words: impl Iterator<Item = &'a str>) -> Result<Stages, String> {
    let mut s = Stages::default();
    for (key, value) in pairs(words) {
        if key == "frames" {
            let (a, b) = value.split_once("..").ok_or("frames")?;
            s.frames = a.parse().map_err(|_| "frames")?..b.parse().map_err(|_| "frames")?;
            continue;
        }
        let v = value.parse::<u64>().map_err(|_| key.to_string())?;
        match key {
            "rectify" => s.rectify = v,
            "costs" => s.costs = v,
            "paths" => s.paths = v,
            "select" => s.select = v,
            "section" => s.section = v,
            "encode" => s.encode = v,
            "other" => s.other = v,
            _ => {}
        }
    }
    Ok(s)
}

/// Fill the counts from the plugin's log: its marker lines (`INDEX COUNT`) and, when it
/// profiled (`fn COUNT NAME` lines), the stages of `profiled` frames. The firmware marks before
/// and after each core call, so each frame takes `2 x calls` marks: its rows' pushes (or the
/// skip), the frame's end, the encoding. A pair's difference includes the marker's own call
/// (7 AArch64 instructions and the call around them; see docs/firmware.md).
///
/// ```
/// use weldstereo_sim::counts::{parse, with_marks};
/// let mut s = parse("frame 0 kind=window calls=4 instructions=0\n").unwrap();
/// let log = "0 100\n0 110\n0 120\n0 150\n0 160\n0 200\n0 200\n0 203\nfn 7 weldstereo_core::rectify::x\ntotal 300\n";
/// with_marks(&mut s, log, Some(0..1)).unwrap();
/// let f = &s.frames[0];
/// assert_eq!((f.rows, f.row_max, f.finish, f.encode, f.instructions), (40, 30, 40, 3, 83));
/// assert_eq!(f.row_counts, [10, 30]);
/// assert_eq!(s.stages[0].rectify, 7);
/// ```
pub fn with_marks(s: &mut Session, log: &str, profiled: Option<Range<u32>>) -> Result<(), String> {
    let mut counts = Vec::new();
    for (i, line) in log.lines().enumerate() {
        let mut w = line.split_whitespace();
        match (w.next(), w.next().and_then(|v| v.parse::<u64>().ok())) {
            (Some("total" | "fn"), Some(_)) => {}
            (Some(_), Some(v)) => counts.push(v),
            _ => return Err(format!("marker log line {}: {line}", i + 1)),
        }
    }
    let needed: usize = s.frames.iter().map(|f| 2 * f.calls).sum();
    if counts.len() != needed {
        return Err(format!(
            "marker log: {} marks, the output's frames make {needed}",
            counts.len()
        ));
    }
    let mut pairs = counts.chunks_exact(2).map(|p| p[1].saturating_sub(p[0]));
    for f in &mut s.frames {
        let rows: Vec<u64> = (2..f.calls).map(|_| pairs.next().unwrap_or(0)).collect();
        f.finish = pairs.next().unwrap_or(0);
        f.encode = pairs.next().unwrap_or(0);
        if f.kind == "skipped" {
            f.row_counts.clear();
        } else {
            f.rows = rows.iter().sum();
            f.row_max = rows.iter().copied().max().unwrap_or(0);
            f.row_counts = rows;
        }
        f.instructions = f.rows + f.finish + f.encode;
    }
    if let Some(frames) = profiled {
        // A run without the per-function profile has no `fn` lines: no stages then.
        let _ = add_profile(s, log, frames);
    }
    Ok(())
}

/// Add the stages of a profiled run's log for the frames `profiled`: its `fn COUNT NAME` lines
/// (other lines are not read, so the log may be another run's of the same program, whose marks
/// are the same again). An error, and no stages, for a log without them.
///
/// ```
/// use weldstereo_sim::counts::{add_profile, parse};
/// let mut s = parse("frame 0 kind=whole calls=4 instructions=0\nframe 1 kind=window calls=4 instructions=0\n").unwrap();
/// add_profile(&mut s, "0 100\nfn 7 weldstereo_core::rectify::x\nfn 5 memcpy\n", 0..1).unwrap();
/// let st = s.stages_for("whole").unwrap();
/// assert_eq!((st.rectify, st.other), (7, 5));
/// assert!(s.stages_for("window").is_none());
/// ```
pub fn add_profile(s: &mut Session, log: &str, profiled: Range<u32>) -> Result<(), String> {
    let mut stages = Stages {
        frames: profiled,
        ..Stages::default()
    };
    for line in log.lines() {
        let mut w = line.split_whitespace();
        if let (Some("fn"), Some(v)) = (w.next(), w.next().and_then(|v| v.parse::<u64>().ok())) {
            stages.add(w.next().unwrap_or(""), v);
        }
    }
    if stages.total() == 0 {
        return Err("the profile log has no `fn` lines".into());
    }
    s.stages.push(stages);
    Ok(())
}

/// The shipped counts files: the weld firmware on the default mock session (the sensor image
/// `weldstereo calib export --mock` writes), measured by `firmware-sim/weld-on-qemu.sh`.
pub const SHIPPED: [(&str, &str); 3] = [
    (
        "thumbv7em-none-eabihf",
        include_str!("../counts/thumbv7em-none-eabihf.txt"),
    ),
    (
        "aarch64-unknown-none",
        include_str!("../counts/aarch64-unknown-none.txt"),
    ),
    (
        "riscv32imac-unknown-none-elf",
        include_str!("../counts/riscv32imac-unknown-none-elf.txt"),
    ),
];

/// A shipped counts file by its target's name, or a counts file's path.
///
/// ```
/// let c = weldstereo_sim::counts::shipped("aarch64-unknown-none").unwrap();
/// assert_eq!(c.raw, (640, 480));
/// assert!(weldstereo_sim::counts::shipped("z80").unwrap_err().contains("thumbv7em"));
/// ```
pub fn shipped(name_or_path: &str) -> Result<Session, String> {
    let (origin, text) =
        crate::shipped_or_file(name_or_path, &SHIPPED, ("counts file", ".txt", "counts"))?;
    let s = parse(&text).map_err(|e| format!("{origin}: {e}"))?;
    if s.frames.is_empty() || s.raw.0 == 0 {
        return Err(format!("{origin}: no weld header or frames"));
    }
    Ok(s)
}

/// Whether a fresh measurement (`measured`) still gives the counts file's figures: each
/// frame's kind, and its instructions, rows and end within `tolerance` (a fraction). Returns
/// the frames compared, or every difference.
///
/// ```
/// use weldstereo_sim::counts::{check, parse};
/// let a = parse("frame 0 kind=window calls=4 instructions=100 rows=90 finish=8 encode=2\n").unwrap();
/// let b = parse("frame 0 kind=window calls=4 instructions=102 rows=92 finish=8 encode=2\n").unwrap();
/// assert_eq!(check(&b, &a, 0.03), Ok(1));
/// assert!(check(&b, &a, 0.01).unwrap_err().contains("frame 0"));
/// ```
pub fn check(measured: &Session, file: &Session, tolerance: f64) -> Result<usize, String> {
    let mut off = Vec::new();
    if measured.frames.len() != file.frames.len() || measured.image != file.image {
        return Err(format!(
            "measured {} frames on image {:08x}, the file has {} on {:08x}",
            measured.frames.len(),
            measured.image,
            file.frames.len(),
            file.image
        ));
    }
    for (m, f) in measured.frames.iter().zip(&file.frames) {
        if m.kind != f.kind {
            off.push(format!("frame {}: {} against {}", m.frame, m.kind, f.kind));
        }
        for (name, got, want) in [
            ("instructions", m.instructions, f.instructions),
            ("rows", m.rows, f.rows),
            ("finish", m.finish, f.finish),
        ] {
            if (got as f64 - want as f64).abs() > tolerance * want as f64 {
                off.push(format!(
                    "frame {} {name}: measured {got}, the file has {want}",
                    m.frame
                ));
            }
        }
    }
    if off.is_empty() {
        Ok(measured.frames.len())
    } else {
        Err(off.join("; "))
    }
}
