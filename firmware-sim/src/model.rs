//! The cycle-budget model: the core's operation counts times a board's instructions per
//! operation and cycles per instruction, played against the sensor's row timing.
//!
//! - Sensor: `height + v_blank` row times per frame; a row is whole at the end of its line.
//! - Core 0 matches the weld's row window (`rows` rows around the freeze line; the host's row
//!   window is 74 rows on the mock) as the rows arrive; a row that arrives while more than
//!   `line_buffer` rows wait is dropped. By default the whole window is buffered (its rows
//!   count in the RAM), so a slow core is late rather than lossy.
//! - Matched rows go through a FIFO of `fifo_rows` rows to core 1 (core 0 itself on a one-core
//!   board), which builds the cross-section and measures it once per frame, then sends the
//!   profile on the link. With [`Split::Rectify`] core 0 only rectifies and core 1 matches the
//!   rectified rows too. A full FIFO holds core 0 back.
//! - FPGA boards match in fabric, `disparity_units` disparities per clock; the profile runs on
//!   the attached CPU.
//!
//! Left out: caches and memory wait states (in the board's cycles per instruction, an
//! assumption), interrupts and DMA. Rectification is counted for the matched rows (the core
//! rectifies only the rows the window needs); an FPGA board rectifies in fabric, in line.

use crate::board::{Board, Kind};
use serde::Serialize;
use weldstereo_core::pipeline::StereoConfig;

/// What is simulated.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Setup {
    /// Image width, px.
    pub width: usize,
    /// Image height, rows.
    pub height: usize,
    /// Frames per second.
    pub fps: f64,
    /// Disparities matched (the weld band's).
    pub disparities: u16,
    /// Rows matched per frame (the weld's row window).
    pub rows: usize,
    /// Vertical blanking, rows.
    pub v_blank: usize,
    /// Rows core 0 can fall behind before a row is dropped.
    pub line_buffer: usize,
    /// The profile message, bytes (before framing).
    pub profile_bytes: usize,
    /// UART baud rate (8N1).
    pub baud: u32,
    /// Classic CAN bit rate instead of the UART: the verdict in one frame, the profile over
    /// ISO-TP with one flow control.
    pub can_bitrate: Option<u32>,
    /// Which stages core 1 runs on a two-core CPU board.
    pub split: Split,
    /// Rows the FIFO between the cores holds; core 0 waits when it is full.
    pub fifo_rows: usize,
}

/// Where a two-core CPU board splits the stages between its cores (one-core boards run all on
/// core 0; FPGA boards match in fabric and measure on the CPU).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Split {
    /// Core 0 rectifies and matches; core 1 builds and measures the cross-section.
    #[default]
    Measure,
    /// Core 0 rectifies; core 1 matches the rectified rows and measures.
    Rectify,
}

impl Default for Setup {
    fn default() -> Self {
        Self {
            width: 640,
            height: 480,
            fps: 30.0,
            disparities: 48,
            rows: 80,
            v_blank: 45,
            line_buffer: 80,
            profile_bytes: 92 + 2 * 200,
            baud: 921_600,
            can_bitrate: None,
            split: Split::Measure,
            fifo_rows: 16,
        }
    }
}

/// The simulation's findings.
#[derive(Clone, Debug, Serialize)]
pub struct Report {
    /// Board name.
    pub board: String,
    /// What was simulated.
    pub setup: Setup,
    /// Core 0's cycles per matched row.
    pub matcher_cycles_per_row: f64,
    /// The matched row's cycles by stage: `(stage, cycles)`.
    pub stage_cycles_per_row: Vec<(&'static str, f64)>,
    /// Cycles of one profile's measures.
    pub profile_cycles: f64,
    /// The work a frame needs over the frame period, per core (FPGA: fabric, then the CPU);
    /// above 1 the core cannot keep up.
    pub utilisation: Vec<f64>,
    /// Most rows in the FIFO between the cores.
    pub fifo_high_water: usize,
    /// Longest arrival-to-matched time of a row, µs.
    pub worst_row_latency_us: f64,
    /// From the freeze line's row on the sensor to the profile's last byte on the link, µs.
    pub freeze_to_sent_us: f64,
    /// Rows dropped because core 0 fell more than `line_buffer` rows behind.
    pub dropped_rows: usize,
    /// RAM the buffers need, bytes.
    pub ram_needed: u64,
    /// RAM the board has, bytes.
    pub ram_board: u64,
    /// Link time over the frame period.
    pub link_utilisation: f64,
    /// `PASS` or `FAIL`.
    pub verdict: &'static str,
    /// Why not PASS.
    pub reasons: Vec<String>,
}

/// Static RAM the core's buffers need: the matcher's exact working memory, the rectifier's raw
/// row rings (48 rows a camera) and remap table (16 px grid), the line buffer of rectified row
/// pairs and the section's bins.
pub fn ram_needed(s: &Setup) -> Result<u64, String> {
    let matcher = StereoConfig::new(s.width, s.disparities)
        .working_memory_bytes()
        .map_err(|e| e.to_string())? as u64;
    let ring = 2 * 48 * s.width as u64;
    let table = ((s.width / 16 + 2) * (s.height / 16 + 2) * 2 * 8) as u64;
    let fifo = (s.line_buffer * s.width * 2) as u64; // rectified left and right rows
    let bins = 8192 * 6;
    Ok(matcher + ring + table + fifo + bins)
}

/// Bits of a classic CAN frame with 8 data bytes: 111, plus stuff bits at a worst-case average
/// of 20 % over the stuffed part.
const CAN_FRAME_BITS: f64 = 111.0 + 0.2 * 98.0;

/// Seconds the link takes for one frame's messages: on a UART the profile's COBS frame with its
/// CRC (10 bits a byte); on CAN the verdict frame, the profile's ISO-TP frames and the flow
/// control.
fn link_seconds(s: &Setup) -> f64 {
    match s.can_bitrate {
        None => {
            let bytes = s.profile_bytes + 6 + (s.profile_bytes + 4).div_ceil(254);
            bytes as f64 * 10.0 / s.baud as f64
        }
        Some(rate) => {
            let frames =
                weldstereo_core::wire::isotp::Link::Classic.frames_for(s.profile_bytes) + 2;
            frames as f64 * CAN_FRAME_BITS / rate as f64
        }
    }
}

/// Simulate three frames of `s` on `b`.
///
/// ```
/// use weldstereo_sim::{board::Board, model::{simulate, Setup}};
/// let fpga = Board::load("fpga-pipeline").unwrap();
/// assert_eq!(simulate(&fpga, &Setup::default()).unwrap().verdict, "PASS");
/// let m4 = Board::load("cortex-m4f-180").unwrap();
/// let r = simulate(&m4, &Setup::default()).unwrap();
/// assert!(r.reasons.iter().any(|why| why.contains("RAM")));
/// ```
pub fn simulate(b: &Board, s: &Setup) -> Result<Report, String> {
    if s.width == 0
        || s.height == 0
        || s.fps.is_nan()
        || s.fps <= 0.0
        || s.rows == 0
        || s.rows > s.height
    {
        return Err("width, height, fps and rows must be positive, rows at most the height".into());
    }
    let cfg = StereoConfig::new(s.width, s.disparities);
    cfg.validate().map_err(|e| e.to_string())?;
    let ops = cfg.row_ops();
    let frame = 1.0 / s.fps;
    let row_time = frame / (s.height + s.v_blank) as f64;
    let (row_secs, profile_secs, profile_cycles, stages) = match b.kind {
        Kind::Cpu => {
            let cpi = b.cycles_per_instruction;
            let rect = ops.pixels as f64 * b.instructions_per_rectified_pixel * cpi;
            let px = ops.pixels as f64 * b.instructions_per_pixel * cpi;
            let cells = ops.cells as f64 * b.instructions_per_cell * cpi;
            let p = b.instructions_per_profile * cpi;
            let stages = vec![
                ("rectification of both views", rect),
                ("per pixel: census, selection, subpixel, checks, median", px),
                ("per cost cell: costs and SGM paths", cells),
            ];
            (
                (rect + px + cells) / (b.clock_mhz * 1e6),
                p / (b.clock_mhz * 1e6),
                p,
                stages,
            )
        }
        Kind::Fpga => {
            let per_px = (s.disparities as u32).div_ceil(b.disparity_units) as f64;
            let c = ops.pixels as f64 * per_px;
            let p = b.instructions_per_profile * b.cycles_per_instruction;
            let stages = vec![("fabric: census to winner, pipelined", c)];
            (
                c / (b.clock_mhz * 1e6),
                p / (b.cpu_clock_mhz * 1e6),
                p,
                stages,
            )
        }
    };
    let cycles_row: f64 = stages.iter().map(|(_, c)| c).sum();
    let second_core = b.cores >= 2 || b.kind == Kind::Fpga;
    // Each matched row's time on core 0 and on core 1.
    let per_row = match (second_core, b.kind, s.split) {
        (true, Kind::Cpu, Split::Rectify) => {
            let rect = stages.first().map_or(0.0, |(_, c)| *c) / (b.clock_mhz * 1e6);
            (rect, row_secs - rect)
        }
        _ => (row_secs, 0.0),
    };
    let run = Pipeline {
        row_time,
        first_row: s.height.saturating_sub(s.rows) / 2,
        per_row,
        profile_secs,
        second_core,
    }
    .run(s, frame, link_seconds(s));
    // The work a frame needs over the frame period (rows dropped still count: they were due).
    let rows = s.rows as f64;
    let utilisation = if second_core {
        vec![
            rows * per_row.0 * s.fps,
            (rows * per_row.1 + profile_secs) * s.fps,
        ]
    } else {
        vec![(rows * row_secs + profile_secs) * s.fps]
    };
    let (worst, dropped, high, freeze_to_sent) =
        (run.worst, run.dropped, run.high, run.freeze_to_sent);
    let ram = ram_needed(s)?;
    let ram_board = b.ram_kib * 1024;
    let link = link_seconds(s) * s.fps;
    let mut reasons = Vec::new();
    if dropped > 0 {
        reasons.push(format!(
            "{dropped} rows dropped: core 0 falls behind the sensor"
        ));
    }
    for (i, u) in utilisation.iter().enumerate() {
        if *u > 1.0 {
            reasons.push(format!("core {i} {:.0} % busy", u * 100.0));
        }
    }
    if freeze_to_sent > frame {
        reasons.push(format!(
            "profile sent {:.1} ms after its freeze line, over the {:.1} ms frame period",
            freeze_to_sent * 1e3,
            frame * 1e3
        ));
    }
    if ram > ram_board {
        reasons.push(format!(
            "needs {ram} bytes of RAM, the board has {ram_board}"
        ));
    }
    Ok(Report {
        board: b.name.clone(),
        setup: *s,
        matcher_cycles_per_row: cycles_row,
        stage_cycles_per_row: stages,
        profile_cycles,
        utilisation,
        fifo_high_water: high,
        worst_row_latency_us: worst * 1e6,
        freeze_to_sent_us: freeze_to_sent * 1e6,
        dropped_rows: dropped,
        ram_needed: ram,
        ram_board,
        link_utilisation: link,
        verdict: if reasons.is_empty() { "PASS" } else { "FAIL" },
        reasons,
    })
}

/// The sensor's rows through the two cores for three frames.
struct Pipeline {
    row_time: f64,
    first_row: usize,
    /// Seconds of a matched row on core 0 and core 1.
    per_row: (f64, f64),
    profile_secs: f64,
    second_core: bool,
}

/// What [`Pipeline::run`] saw.
struct Run {
    /// Longest arrival-to-matched time of a row, s.
    worst: f64,
    dropped: usize,
    /// Most rows waiting in the FIFO between the cores.
    high: usize,
    freeze_to_sent: f64,
}

impl Pipeline {
    fn run(&self, s: &Setup, frame: f64, link: f64) -> Run {
        let (t0, t1) = self.per_row;
        let (mut free0, mut free1) = (0.0f64, 0.0f64);
        let mut out = Run {
            worst: 0.0,
            dropped: 0,
            high: 0,
            freeze_to_sent: 0.0,
        };
        // Core 1's start time of each row that went through the FIFO.
        let mut taken: Vec<f64> = Vec::new();
        for k in 0..3 {
            let t_frame = k as f64 * frame;
            let mut last_done = t_frame;
            let freeze_arrives = t_frame + (self.first_row + 1) as f64 * self.row_time;
            for r in 0..s.rows {
                let arrive = t_frame + (self.first_row + r + 1) as f64 * self.row_time;
                let behind = ((free0 - arrive) / t0.max(1e-12)).ceil().max(0.0) as usize;
                if behind > s.line_buffer {
                    out.dropped += 1;
                    continue;
                }
                let mut done0 = free0.max(arrive) + t0;
                if !self.second_core {
                    free0 = done0;
                    out.worst = out.worst.max(done0 - arrive);
                    last_done = done0;
                    continue;
                }
                // A full FIFO holds core 0 until core 1 takes the row `fifo_rows` back.
                if let Some(&left) = taken
                    .len()
                    .checked_sub(s.fifo_rows)
                    .and_then(|i| taken.get(i))
                {
                    done0 = done0.max(left);
                }
                free0 = done0;
                let start1 = free1.max(done0);
                free1 = start1 + t1;
                let waiting = taken.iter().rev().take_while(|t| **t > done0).count();
                out.high = out.high.max(waiting + usize::from(start1 > done0));
                taken.push(start1);
                out.worst = out.worst.max(free1 - arrive);
                last_done = free1;
            }
            let start = if self.second_core {
                last_done.max(free1)
            } else {
                last_done.max(free0)
            };
            let done = start + self.profile_secs;
            if self.second_core {
                free1 = done;
            } else {
                free0 = done;
            }
            out.freeze_to_sent = out.freeze_to_sent.max(done + link - freeze_arrives);
        }
        out
    }
}

/// What a sweep varies.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Sweep {
    /// Frames per second, 1..=2000.
    Fps,
    /// Image width, multiples of 16 up to 4096.
    Width,
    /// Disparities, multiples of 16 up to 256.
    Disparities,
}

/// The highest value of `what` the board holds with the rest of `s`, if any.
///
/// ```
/// use weldstereo_sim::{board::Board, model::{sweep, Setup, Sweep}};
/// let b = Board::load("cortex-m7-600").unwrap();
/// let fps = sweep(&b, &Setup::default(), Sweep::Fps).unwrap();
/// assert!(fps >= 1.0);
/// ```
pub fn sweep(b: &Board, s: &Setup, what: Sweep) -> Option<f64> {
    let passes = |v: u32| {
        let mut t = *s;
        match what {
            Sweep::Fps => t.fps = v as f64,
            Sweep::Width => t.width = v as usize * 16,
            Sweep::Disparities => t.disparities = v as u16 * 16,
        }
        simulate(b, &t).is_ok_and(|r| r.verdict == "PASS")
    };
    let (mut lo, mut hi) = match what {
        Sweep::Fps => (1, 2000),
        Sweep::Width => (4, 256),
        Sweep::Disparities => (1, 16),
    };
    if !passes(lo) {
        return None;
    }
    // Passing falls off monotonically in each of these: bisect for the last pass.
    while lo < hi {
        let mid = (lo + hi).div_ceil(2);
        if passes(mid) {
            lo = mid;
        } else {
            hi = mid - 1;
        }
    }
    Some(match what {
        Sweep::Fps => lo as f64,
        Sweep::Width | Sweep::Disparities => lo as f64 * 16.0,
    })
}
