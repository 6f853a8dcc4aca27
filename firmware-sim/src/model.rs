//! The cycle-budget model: the weld firmware's measured instructions ([`crate::counts`], the
//! real sensor on a mock session under QEMU, row by row and frame by frame) times a board's
//! cycles per instruction, played against the sensor's row timing.
//!
//! - Sensor: `height + v_blank` row times per frame; a row is whole at the end of its line and
//!   waits in a line buffer of `line_buffer` raw row pairs until core 0 takes it; a row that
//!   finds the buffer full is dropped. The camera interface crops each frame to the raw rows
//!   the sensor reads ([`Frame::raw_rows_needed`](weldstereo_core::sensor::Frame::raw_rows_needed),
//!   set before the frame starts: a window frame's from the frame before); the firmware skips
//!   the others, and they never reach the line buffer.
//! - Each row costs what its push measured (rectification, matching and the section's row
//!   work of that frame kind); the frame's end (the last rows' drain, the section, the
//!   measures, the rules) and the message's encoding what theirs did; then the message goes
//!   out on the link.
//! - Steady state: window frames, each played with the session's last window frame, over
//!   [`STEADY_FRAMES`] frames played twice (the second time is reported). The sensor matches a
//!   frame whole only after a miss (and once after lock-on): a whole frame's work is reported
//!   as the time it takes, as lock-on's (its locking and survey frames, as after a relock) is.
//! - Two cores ([`Split`]): core 1 takes the frame's end and encoding while core 0 goes on
//!   with the next frame's rows (the sensor's arena twice), and by default also each row's
//!   work past the costs (or past rectification), through a FIFO of `fifo_rows` rows; the
//!   shares are the stages of the per-function profile.
//! - FPGA boards match in fabric, in line with the sensor, `disparity_units` disparities per
//!   clock over the whole row; their CPU runs the rest (the counts of its ISA without the
//!   matcher's share).
//!
//! Left out, in the board's cycles per instruction (an assumption per board): caches, memory
//! wait states, interrupts; the rows arrive by DMA at no CPU cost.

use crate::board::{Board, Kind};
use crate::counts::{FrameCount, Session};
use serde::Serialize;
use std::collections::VecDeque;

/// Frames of the steady state played (twice: the first warms the cores and the line buffer up).
pub const STEADY_FRAMES: usize = 30;

/// What is simulated besides the counts.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Setup {
    /// Frames per second.
    pub fps: f64,
    /// Vertical blanking, rows.
    pub v_blank: usize,
    /// Raw row pairs buffered for core 0; a row that finds them all waiting is dropped.
    pub line_buffer: usize,
    /// UART baud rate (8N1).
    pub baud: u32,
    /// Classic CAN bit rate instead of the UART: the verdict in one frame, the profile over
    /// ISO-TP with one flow control.
    pub can_bitrate: Option<u32>,
    /// How a two-core CPU board shares the work.
    pub split: Split,
    /// Rows the FIFO between the cores holds ([`Split::Rectify`]); core 0 waits when full.
    pub fifo_rows: usize,
}

/// Where a two-core CPU board splits the work (one-core boards run all on core 0).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Split {
    /// Core 0 pushes the rows; core 1 runs the frame's end and the encoding.
    Measure,
    /// Core 0 rectifies; core 1 the rest of each row, the frame's end and the encoding.
    Rectify,
    /// Core 0 rectifies and computes the costs (census, Hamming and intensity terms); core 1
    /// aggregates, selects, does the section's row work, the frame's end and the encoding (the
    /// most even of the three on the A53's counts).
    #[default]
    Costs,
}

impl Default for Setup {
    fn default() -> Self {
        Self {
            fps: 30.0,
            v_blank: 45,
            line_buffer: 80,
            baud: 921_600,
            can_bitrate: None,
            split: Split::Costs,
            fifo_rows: 16,
        }
    }
}

/// One frame kind's figures in the steady state.
#[derive(Clone, Debug, Serialize)]
pub struct FrameFigures {
    /// `window`.
    pub kind: String,
    /// Its instructions: rows, the frame's end, the encoding.
    pub instructions: u64,
    /// The most one row took, instructions.
    pub row_max: u64,
    /// Its busiest core's work, ms.
    pub busy_ms: f64,
    /// Worst time from its freeze line's row on the sensor to its message's last byte on the
    /// link, ms.
    pub freeze_to_sent_ms: f64,
    /// Its rows dropped over the steady state.
    pub dropped_rows: usize,
}

/// The simulation's findings.
#[derive(Clone, Debug, Serialize)]
pub struct Report {
    /// Board name.
    pub board: String,
    /// The counts played (the target they were measured on).
    pub counts: String,
    /// The sensor image they were measured with.
    pub image: String,
    /// Raw `(width, height)`.
    pub raw: (usize, usize),
    /// What was simulated.
    pub setup: Setup,
    /// The steady state's frame kinds.
    pub frames: Vec<FrameFigures>,
    /// Each core's work over the steady state's time (FPGA: the fabric, then the CPU); above 1
    /// the core cannot keep up.
    pub utilisation: Vec<f64>,
    /// Most rows in the FIFO between the cores.
    pub fifo_high_water: usize,
    /// Rows dropped over the steady state.
    pub dropped_rows: usize,
    /// Worst freeze line to message sent over the steady state, ms.
    pub freeze_to_sent_ms: f64,
    /// Lock-on's work (its locking and survey frames; again after a relock), ms.
    pub lock_on_ms: f64,
    /// A whole frame's work on its busiest core (the frame after lock-on or a miss), ms.
    pub whole_frame_ms: f64,
    /// RAM the weld sensor needs: its arena, both remap tables and the line buffer (and a
    /// second arena on two cores, where core 1 ends a frame while core 0 takes the next
    /// frame's rows), bytes.
    pub ram_needed: u64,
    /// RAM the board has, bytes.
    pub ram_board: u64,
    /// Link time over the frame period.
    pub link_utilisation: f64,
    /// Whether the board keeps up in time: nothing dropped, no core and not the link over its
    /// time, every message sent within a frame period of its freeze line (RAM aside).
    pub keeps_up: bool,
    /// `PASS` (it keeps up and its RAM holds the sensor) or `FAIL`.
    pub verdict: &'static str,
    /// Why not PASS.
    pub reasons: Vec<String>,
}

/// Bits of a classic CAN frame with 8 data bytes: 111, plus stuff bits at a worst-case average
/// of 20 % over the stuffed part.
const CAN_FRAME_BITS: f64 = 111.0 + 0.2 * 98.0;

/// The profile message inside a UART frame of `sent` bytes (COBS: a byte per 254 and the
/// delimiter; the CRC-32 and the length, 6 bytes in all besides).
fn message_bytes(sent: usize) -> usize {
    (0..=sent)
        .rev()
        .find(|p| p + 6 + (p + 4).div_ceil(254) <= sent)
        .unwrap_or(0)
}

/// Seconds the link takes for a message sent as a `sent`-byte UART frame: the frame at 10
/// bits a byte, or on CAN the verdict frame, the message's ISO-TP frames and the flow control.
fn link_seconds(s: &Setup, sent: usize) -> f64 {
    match s.can_bitrate {
        None => sent as f64 * 10.0 / f64::from(s.baud),
        Some(rate) => {
            let m = message_bytes(sent);
            let frames = weldstereo_core::wire::isotp::Link::Classic.frames_for(m) + 2;
            frames as f64 * CAN_FRAME_BITS / f64::from(rate)
        }
    }
}

/// The work of one frame, seconds: each row's on core 0 and core 1, then the frame's end and
/// encoding (on core 1 when there is one), and the freeze row.
#[derive(Clone, Debug)]
struct Work {
    rows: Vec<(f64, f64)>,
    /// The rows the frame reads: the camera interface crops the frame to them, so the others
    /// never reach the line buffer (their skips' few instructions are left out).
    needed: std::ops::Range<usize>,
    end: f64,
    freeze: usize,
    sent: usize,
}

/// The session's last whole and window frames.
fn steady(c: &Session) -> Result<(&FrameCount, &FrameCount), String> {
    let pick = |kind| {
        c.last(kind)
            .ok_or_else(|| format!("the counts have no {kind} frame with its rows' counts"))
    };
    Ok((pick("whole")?, pick("window")?))
}

/// The freeze row the session's messages gave (their median), else the middle row.
fn freeze_row(c: &Session) -> usize {
    let mut rows: Vec<u32> = c.frames.iter().filter_map(|f| f.freeze).collect();
    rows.sort_unstable();
    rows.get(rows.len() / 2)
        .map_or(c.raw.1 / 2, |r| *r as usize)
}

/// The fractions of a row's instructions in frames of `kind` that are rectification, the costs
/// and the whole matcher, from that kind's profile (the window frames' where the kind has
/// none; rows only: the frame's end neither rectifies nor matches).
fn row_shares(c: &Session, kind: &str) -> Result<(f64, f64, f64), String> {
    let st = c
        .stages_for(kind)
        .or_else(|| c.stages_for("window"))
        .ok_or("the counts have no stages (the plugin's per-function profile)")?;
    let profiled = c.frames.iter().filter(|f| st.frames.contains(&f.frame));
    let rows: u64 = profiled.map(|f| f.rows).sum();
    if rows == 0 {
        return Err("the profiled frames have no rows".into());
    }
    // Rectification runs only in the rows; the matcher nearly so (the frame's end drains its
    // last rows). What is left of a row is the section's row work and code outside the core.
    let share = |n: u64| n as f64 / rows as f64;
    let rectify = share(st.rectify).min(1.0);
    let matcher = share(st.matcher()).min(1.0 - rectify);
    Ok((rectify, share(st.costs).min(matcher), matcher))
}

/// A frame's work on `b`.
fn work(b: &Board, s: &Setup, c: &Session, f: &FrameCount) -> Result<Work, String> {
    let secs = |instructions: f64| instructions * b.cycles_per_instruction / (b.cpu_mhz() * 1e6);
    let two = b.cores >= 2 && b.kind == Kind::Cpu;
    let (rectify, costs, matcher) = row_shares(c, &f.kind)?;
    let fabric = fabric_seconds(b, c, f);
    let rows = f
        .row_counts
        .iter()
        .map(|&n| {
            let n = n as f64;
            let on_0 = |share: f64| (secs(n * share), secs(n * (1.0 - share)));
            match (b.kind, two, s.split) {
                (Kind::Fpga, ..) => (fabric, secs(n * (1.0 - matcher - rectify))),
                (Kind::Cpu, true, Split::Rectify) => on_0(rectify),
                (Kind::Cpu, true, Split::Costs) => on_0((rectify + costs).min(1.0)),
                _ => (secs(n), 0.0),
            }
        })
        .collect();
    Ok(Work {
        rows,
        needed: f.needed.clone().unwrap_or(0..c.raw.1),
        end: secs((f.finish + f.encode) as f64),
        freeze: freeze_row(c),
        sent: f.sent,
    })
}

/// What playing frames saw.
#[derive(Default)]
struct Played {
    dropped: Vec<usize>,
    high: usize,
    freeze_to_sent: Vec<f64>,
}

/// The sensor's rows through the cores, frame after frame.
struct Cores<'a> {
    setup: &'a Setup,
    row_time: f64,
    frame_time: f64,
    /// Rows go on to core 1 through the FIFO (the rectify and costs splits, or an FPGA's CPU
    /// after its fabric).
    rows_on_1: bool,
    /// The frame's end runs on core 1 (any second core).
    second: bool,
    free: [f64; 2],
    /// Core 0's start times of the rows in the line buffer.
    waiting: VecDeque<f64>,
    /// Core 1's start times of the rows that went through the FIFO.
    taken: VecDeque<f64>,
}

impl Cores<'_> {
    /// Play frame `k` of `w`, noting its rows dropped and its freeze line to sent in `out`.
    fn frame(&mut self, k: usize, w: &Work, out: &mut Played) -> usize {
        let t0 = k as f64 * self.frame_time;
        let mut dropped = 0;
        let freeze = t0 + (w.freeze + 1) as f64 * self.row_time;
        let mut last = t0;
        for (r, &(a, b)) in w.rows.iter().enumerate() {
            if !w.needed.contains(&r) {
                continue;
            }
            let arrive = t0 + (r + 1) as f64 * self.row_time;
            while self.waiting.front().is_some_and(|&start| start <= arrive) {
                self.waiting.pop_front();
            }
            if self.waiting.len() >= self.setup.line_buffer {
                dropped += 1;
                continue;
            }
            let start0 = self.free[0].max(arrive);
            self.waiting.push_back(start0);
            let mut done0 = start0 + a;
            if !self.rows_on_1 {
                self.free[0] = done0;
                last = done0;
                continue;
            }
            // A full FIFO holds core 0 until core 1 takes the row `fifo_rows` back.
            let n = self.taken.len();
            if let Some(&left) = n
                .checked_sub(self.setup.fifo_rows)
                .and_then(|i| self.taken.get(i))
            {
                done0 = done0.max(left);
            }
            self.free[0] = done0;
            let start1 = self.free[1].max(done0);
            self.free[1] = start1 + b;
            let queued = self.taken.iter().rev().take_while(|t| **t > done0).count();
            out.high = out.high.max(queued + usize::from(start1 > done0));
            self.taken.push_back(start1);
            if self.taken.len() > self.setup.fifo_rows + 1 {
                self.taken.pop_front();
            }
            last = self.free[1];
        }
        // The frame's end on core 1 when there is one (core 0 goes on with the next rows).
        let core = usize::from(self.second);
        let start = last.max(self.free[core]);
        let done = start + w.end;
        self.free[core] = done;
        let sent = done + link_seconds(self.setup, w.sent);
        out.freeze_to_sent.push(sent - freeze);
        out.dropped.push(dropped);
        dropped
    }
}

/// Simulate the steady cycle of `c`'s session on `b`.
///
/// ```
/// use weldstereo_sim::{board::Board, counts, model::{simulate, Setup}};
/// let b = Board::load("cortex-m7-600").unwrap();
/// let c = counts::shipped(&b.counts).unwrap();
/// let r = simulate(&b, &c, &Setup::default()).unwrap();
/// assert_eq!(r.frames.len(), 1);
/// assert!(r.ram_needed > c.arena);
/// ```
pub fn simulate(b: &Board, c: &Session, s: &Setup) -> Result<Report, String> {
    if !(s.fps.is_finite() && s.fps > 0.0) || s.line_buffer == 0 {
        return Err("fps and line_buffer must be positive".into());
    }
    let (whole, window) = steady(c)?;
    let frame_time = 1.0 / s.fps;
    let row_time = frame_time / (c.raw.1 + s.v_blank) as f64;
    let (whole_work, work) = (work(b, s, c, whole)?, work(b, s, c, window)?);
    let second = (b.cores >= 2 && b.kind == Kind::Cpu) || b.kind == Kind::Fpga;
    let mut cores = Cores {
        setup: s,
        row_time,
        frame_time,
        rows_on_1: b.kind == Kind::Fpga || (second && s.split != Split::Measure),
        second,
        free: [0.0; 2],
        waiting: VecDeque::new(),
        taken: VecDeque::new(),
    };
    // Twice over; the second time is the steady state.
    let mut warm = Played::default();
    let mut out = Played::default();
    let cycle = STEADY_FRAMES;
    for k in 0..2 * cycle {
        let into = if k < cycle { &mut warm } else { &mut out };
        cores.frame(k, &work, into);
    }
    // A frame's work on core 0 and core 1.
    let load = |w: &Work| {
        let rows = w
            .rows
            .iter()
            .fold((0.0, 0.0), |(a, b), r| (a + r.0, b + r.1));
        if second {
            (rows.0, rows.1 + w.end)
        } else {
            (rows.0 + w.end, 0.0)
        }
    };
    let (loads, whole_load) = (load(&work), load(&whole_work));
    let worst = out.freeze_to_sent.iter().copied().fold(0.0, f64::max);
    let dropped: usize = out.dropped.iter().sum();
    let figures = vec![FrameFigures {
        kind: window.kind.clone(),
        instructions: window.instructions,
        row_max: window.row_max,
        busy_ms: loads.0.max(loads.1) * 1e3,
        freeze_to_sent_ms: worst * 1e3,
        dropped_rows: dropped,
    }];
    // The work the frames need over their time (rows dropped count too: they were due).
    let due = |core: f64| core / frame_time;
    let mut utilisation = vec![due(loads.0)];
    if second {
        utilisation.push(due(loads.1));
    }
    let lock_on: u64 = c
        .frames
        .iter()
        .filter(|f| f.kind == "locking" || f.kind == "survey")
        .map(|f| f.instructions)
        .sum();
    let lock_on_ms = lock_on as f64 * b.cycles_per_instruction / (b.cpu_mhz() * 1e3);
    let line_bytes = (s.line_buffer * 2 * c.raw.0) as u64;
    // Core 1 ends a frame while core 0 takes the next frame's rows: a second arena.
    let arenas = if second && b.kind == Kind::Cpu { 2 } else { 1 };
    let ram = arenas * c.arena + c.tables + line_bytes;
    let ram_board = b.ram_kib * 1024;
    let link = link_seconds(s, window.sent) * s.fps;
    let mut reasons = Vec::new();
    if dropped > 0 {
        reasons.push(format!(
            "{dropped} rows dropped over {cycle} frames: core 0 falls behind the sensor"
        ));
    }
    for (i, u) in utilisation.iter().enumerate() {
        if *u > 1.0 {
            reasons.push(format!("core {i} {:.0} % busy", u * 100.0));
        }
    }
    if worst > frame_time {
        reasons.push(format!(
            "a message sent {:.1} ms after its freeze line, over the {:.1} ms frame period",
            worst * 1e3,
            frame_time * 1e3
        ));
    }
    if link > 1.0 {
        reasons.push(format!("the link {:.0} % busy", link * 100.0));
    }
    let keeps_up = reasons.is_empty();
    if ram > ram_board {
        reasons.push(format!(
            "needs {ram} bytes of RAM, the board has {ram_board}"
        ));
    }
    Ok(Report {
        board: b.name.clone(),
        counts: b.counts.clone(),
        image: format!("{:08x}", c.image),
        raw: c.raw,
        setup: *s,
        frames: figures,
        utilisation,
        fifo_high_water: out.high,
        dropped_rows: dropped,
        freeze_to_sent_ms: worst * 1e3,
        lock_on_ms,
        whole_frame_ms: whole_load.0.max(whole_load.1) * 1e3,
        ram_needed: ram,
        ram_board,
        link_utilisation: link,
        keeps_up,
        verdict: if reasons.is_empty() { "PASS" } else { "FAIL" },
        reasons,
    })
}

/// An FPGA's fabric time per row of frame `f`: the whole row, `disparity_units` of the band's
/// disparities per clock.
fn fabric_seconds(b: &Board, c: &Session, f: &FrameCount) -> f64 {
    let band = u32::from(f.band.max(16));
    (c.raw.0 as f64) * f64::from(band.div_ceil(b.disparity_units.max(1))) / (b.clock_mhz * 1e6)
}

/// The highest frame rate (0.1 to 2000, in steps of 0.1) at which `b` keeps up in time ([`Report::keeps_up`],
/// RAM aside: the report says whether it fits), if any.
///
/// ```
/// use weldstereo_sim::{board::Board, counts, model::{sweep_fps, Setup}};
/// let b = Board::load("fpga-pipeline").unwrap();
/// let c = counts::shipped(&b.counts).unwrap();
/// assert!(sweep_fps(&b, &c, &Setup::default()).unwrap() >= 30.0);
/// ```
pub fn sweep_fps(b: &Board, c: &Session, s: &Setup) -> Option<f64> {
    let passes = |tenths: u32| {
        let t = Setup {
            fps: f64::from(tenths) / 10.0,
            ..*s
        };
        simulate(b, c, &t).is_ok_and(|r| r.keeps_up)
    };
    let (mut lo, mut hi) = (1, 20_000);
    if !passes(lo) {
        return None;
    }
    // Passing falls off monotonically with the rate: bisect for the last pass.
    while lo < hi {
        let mid = (lo + hi).div_ceil(2);
        if passes(mid) {
            lo = mid;
        } else {
            hi = mid - 1;
        }
    }
    Some(f64::from(lo) / 10.0)
}
