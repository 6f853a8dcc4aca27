//! The weld firmware's instruction counts, frame by frame (docs/firmware.md): from its own
//! lines where the target counts them (Cortex-M: SysTick under `-icount`), or from the lines
//! and the instruction-counting plugin's marker log where it does not (QEMU user mode).

use std::fmt;

/// What one frame of the weld firmware took, instructions.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct FrameCount {
    /// Frame number.
    pub frame: u32,
    /// What the sensor did with it (`locking`, `survey`, `whole`, `window`, `skipped`).
    pub kind: String,
    /// Core calls the frame made (row pushes and the frame's end; 1 for a skip).
    pub calls: usize,
    /// All of the frame's.
    pub instructions: u64,
    /// The rows' pushes.
    pub rows: u64,
    /// The most one row took.
    pub row_max: u64,
    /// The frame's end (the section, the measures, the message), or the skip.
    pub finish: u64,
}

impl fmt::Display for FrameCount {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "frame {} kind={} calls={} instructions={} rows={} row_max={} finish={}",
            self.frame,
            self.kind,
            self.calls,
            self.instructions,
            self.rows,
            self.row_max,
            self.finish
        )
    }
}

/// The `frame ...` lines of the firmware's output (or of a counts file).
///
/// ```
/// let out = "weld image=0 raw=64x48 arena=8 B\n\
///            frame 0 kind=window calls=3 instructions=30 rows=20 row_max=12 finish=10 refused=0\n\
///            frame 1 kind=skipped calls=1 instructions=4\n";
/// let frames = weldstereo_sim::counts::parse(out).unwrap();
/// assert_eq!((frames[0].rows, frames[0].finish, frames[1].finish), (20, 10, 4));
/// ```
pub fn parse(output: &str) -> Result<Vec<FrameCount>, String> {
    let mut out = Vec::new();
    for (i, line) in output.lines().enumerate() {
        let mut words = line.split_whitespace();
        if words.next() != Some("frame") {
            continue;
        }
        let bad = |what: &str| format!("line {}: {what}: {line}", i + 1);
        let frame = words
            .next()
            .and_then(|w| w.parse().ok())
            .ok_or_else(|| bad("no frame number"))?;
        let mut c = FrameCount {
            frame,
            ..FrameCount::default()
        };
        for w in words {
            let (key, value) = w.split_once('=').ok_or_else(|| bad("expected key=value"))?;
            let num = || value.parse::<u64>().map_err(|_| bad(key));
            match key {
                "kind" => c.kind = value.to_string(),
                "calls" => c.calls = num()? as usize,
                "instructions" => c.instructions = num()?,
                "rows" => c.rows = num()?,
                "row_max" => c.row_max = num()?,
                "finish" => c.finish = num()?,
                _ => {}
            }
        }
        if c.kind == "skipped" {
            c.finish = c.instructions;
        }
        if c.calls == 0 {
            return Err(bad("no calls="));
        }
        out.push(c);
    }
    Ok(out)
}

/// Fill the counts from the plugin's marker log (`INDEX COUNT` lines, then `total COUNT`):
/// the firmware marks before and after each core call, so each frame takes `2 x calls` marks,
/// its last pair the frame's end. A pair's difference includes the marker's own call (its 7
/// AArch64 instructions and the call around them; see docs/firmware.md).
///
/// ```
/// use weldstereo_sim::counts::{parse, with_marks};
/// let mut f = parse("frame 0 kind=window calls=3 instructions=0\n").unwrap();
/// with_marks(&mut f, "0 100\n0 110\n0 120\n0 150\n0 160\n0 200\ntotal 300\n").unwrap();
/// assert_eq!((f[0].rows, f[0].row_max, f[0].finish, f[0].instructions), (40, 30, 40, 80));
/// ```
pub fn with_marks(frames: &mut [FrameCount], marks: &str) -> Result<(), String> {
    let mut counts = Vec::new();
    for (i, line) in marks.lines().enumerate() {
        let mut w = line.split_whitespace();
        match (w.next(), w.next().and_then(|v| v.parse::<u64>().ok())) {
            (Some("total"), Some(_)) => {}
            (Some(_), Some(v)) => counts.push(v),
            _ => return Err(format!("marker log line {}: {line}", i + 1)),
        }
    }
    let needed: usize = frames.iter().map(|f| 2 * f.calls).sum();
    if counts.len() != needed {
        return Err(format!(
            "marker log: {} marks, the output's frames make {needed}",
            counts.len()
        ));
    }
    let mut pairs = counts.chunks_exact(2).map(|p| p[1].saturating_sub(p[0]));
    for f in frames {
        let (mut rows, mut row_max) = (0, 0);
        for _ in 1..f.calls {
            let d = pairs.next().unwrap_or(0);
            rows += d;
            row_max = row_max.max(d);
        }
        f.finish = pairs.next().unwrap_or(0);
        f.rows = rows;
        f.row_max = row_max;
        f.instructions = rows + f.finish;
    }
    Ok(())
}
