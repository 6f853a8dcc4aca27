//! The weld sensor as a board runs it, on any target: boot from a sensor image, take a
//! session's raw rows in sensor order from a rows file (docs/firmware.md), and write every wire
//! frame the sensor would send on its UART to a file. The target gives the files, the text
//! output and the instruction clock ([`Board`]); everything else is here, in fixed buffers on
//! the stack.

use core::fmt;
use weldstereo_core::sensor::image::{ImageError, SensorImage};
use weldstereo_core::sensor::{FrameKind, Report, SensorConfig, SensorError, Stamp, WeldSensor};
use weldstereo_core::wire::{uart, Profile, Status};

/// Largest sensor image, bytes.
pub const IMAGE_MAX: usize = 64 * 1024;
/// Largest remap table, entries (i16) per view.
pub const TABLE_MAX: usize = 16 * 1024;
/// The arena, 8-byte words: 512 KiB (the default 640x480 weld takes 365,744 B).
pub const ARENA_WORDS: usize = 64 * 1024;
/// Widest raw row, px.
pub const WIDTH_MAX: usize = 2048;
/// Random pixels the lane forms are checked on at start, and their seed.
const LANES_ROUNDS: usize = 2000;
const LANES_SEED: u32 = 0x5eed;
/// The rows file's magic, version, header and frame record (host-v4l2/src/rows_file.rs).
const ROWS_MAGIC: &[u8; 4] = b"WSRW";
const ROWS_VERSION: usize = 1;
const ROWS_HEADER: usize = 16;
const ROWS_RECORD: usize = 24;

/// A file on the board's host.
pub trait HostFile {
    /// Read up to `buf.len()` bytes; `Some(0)` at the end of the file, `None` on an error.
    fn read(&mut self, buf: &mut [u8]) -> Option<usize>;
    /// Write all of `bytes`; false on an error.
    fn write_all(&mut self, bytes: &[u8]) -> bool;

    /// Fill `buf`: `Some(false)` at a clean end of file (nothing read), `None` on an error or
    /// an end part way.
    fn read_exact(&mut self, buf: &mut [u8]) -> Option<bool> {
        let mut at = 0;
        while let Some(rest) = buf.get_mut(at..).filter(|r| !r.is_empty()) {
            match self.read(rest)? {
                0 if at == 0 => return Some(false),
                0 => return None,
                n => at += n,
            }
        }
        Some(true)
    }
}

/// What the program needs of its target.
pub trait Board {
    /// Its files.
    type File: HostFile;
    /// Open a file for reading.
    fn open(&mut self, path: &str) -> Option<Self::File>;
    /// Create (or truncate) a file for writing.
    fn create(&mut self, path: &str) -> Option<Self::File>;
    /// Print a line of text.
    fn line(&mut self, text: fmt::Arguments<'_>);
    /// Instructions executed so far, where the target counts them; where it does not (QEMU
    /// user mode), 0, and the call is a marker the instruction-counting plugin logs.
    fn now(&mut self) -> u64;
}

/// The three files the program works on.
#[derive(Clone, Copy, Debug)]
pub struct Paths<'a> {
    /// The sensor image.
    pub image: &'a str,
    /// The rows file.
    pub rows: &'a str,
    /// The UART capture to write.
    pub out: &'a str,
}

impl<'a> Paths<'a> {
    /// From the words of a command line: `[weld] IMAGE ROWS OUT`, each defaulting to
    /// `weld.img`, `weld.rows`, `weld.uart`.
    pub fn from_words(mut words: impl Iterator<Item = &'a str>) -> Self {
        let first = words.next();
        let image = match first {
            Some("weld") => words.next(),
            other => other,
        };
        Self {
            image: image.unwrap_or("weld.img"),
            rows: words.next().unwrap_or("weld.rows"),
            out: words.next().unwrap_or("weld.uart"),
        }
    }
}

/// Run the session; prints one line per frame and a summary. On an error, prints it as one
/// line and returns false.
pub fn run<B: Board>(board: &mut B, paths: Paths<'_>) -> bool {
    // The target's SIMD lane forms against their scalar references first.
    if let Err(round) = weldstereo_core::selftest::lanes_agree(LANES_SEED, LANES_ROUNDS) {
        board.line(format_args!(
            "weld: the SIMD lane forms differ from the scalar ones (round {round})"
        ));
        return false;
    }
    board.line(format_args!("lanes agree rounds={LANES_ROUNDS}"));
    let mut image = [0u8; IMAGE_MAX];
    let mut tables = ([0i16; TABLE_MAX], [0i16; TABLE_MAX]);
    let mut arena = [0u64; ARENA_WORDS];
    let mut row = [0u8; 2 * WIDTH_MAX];
    let buffers = Buffers {
        image: &mut image,
        left: &mut tables.0,
        right: &mut tables.1,
        arena: &mut arena,
        row: &mut row,
    };
    let mut failed = None;
    session(board, paths, buffers, &mut failed);
    match failed {
        Some((path, what)) => {
            board.line(format_args!("weld: {path}: {what}"));
            false
        }
        None => true,
    }
}

struct Buffers<'b> {
    image: &'b mut [u8],
    left: &'b mut [i16],
    right: &'b mut [i16],
    arena: &'b mut [u64],
    row: &'b mut [u8],
}

/// Why the session stopped: the core's typed errors, or the program's own.
enum What {
    Image(ImageError),
    Sensor(SensorError),
    Text(&'static str),
}

impl fmt::Display for What {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            What::Image(e) => e.fmt(f),
            What::Sensor(e) => e.fmt(f),
            What::Text(t) => f.write_str(t),
        }
    }
}

fn session<'p, B: Board>(
    board: &mut B,
    paths: Paths<'p>,
    buf: Buffers<'_>,
    failed: &mut Option<(&'p str, What)>,
) {
    let fail = |path, what| Some((path, what));
    let image_path = paths.image;
    let n = match read_file(board, image_path, buf.image) {
        Ok(n) => n,
        Err(what) => return *failed = fail(image_path, What::Text(what)),
    };
    let bytes = buf.image.get(..n).unwrap_or_default();
    let booted = boot(bytes, buf.left, buf.right, buf.arena);
    let (mut sensor, checksum, arena_bytes) = match booted {
        Ok(b) => b,
        Err(what) => return *failed = fail(image_path, what),
    };
    let cfg = *sensor.config();
    board.line(format_args!(
        "weld image={:08x} raw={}x{} arena={} B tables={} B",
        checksum,
        cfg.raw_size.0,
        cfg.raw_size.1,
        arena_bytes,
        2 * cfg.shape.entries() * core::mem::size_of::<i16>()
    ));
    let Some(mut input) = board.open(paths.rows) else {
        return *failed = fail(paths.rows, What::Text("cannot open"));
    };
    if let Err(what) = check_rows_header(&mut input, cfg.raw_size) {
        return *failed = fail(paths.rows, What::Text(what));
    }
    let Some(mut output) = board.create(paths.out) else {
        return *failed = fail(paths.out, What::Text("cannot create"));
    };
    let mut link = Link::default();
    let (w, h) = cfg.raw_size;
    let Some(row) = buf.row.get_mut(..2 * w) else {
        return *failed = fail(
            paths.rows,
            What::Text("rows wider than the firmware's WIDTH_MAX"),
        );
    };
    let mut record = [0u8; ROWS_RECORD];
    let mut frames = 0u32;
    loop {
        match input.read_exact(&mut record) {
            Some(true) => {}
            Some(false) => break,
            None => return *failed = fail(paths.rows, What::Text("a frame record is cut short")),
        }
        let stamp = stamp_of(&record);
        let (due, fed) = if record[0] != 0 {
            let status = Status(u16::from_le_bytes([record[2], record[3]]));
            let t = board.now();
            let due = sensor.skip_frame(stamp, status).is_some();
            (due, Fed::skipped(board.now().saturating_sub(t)))
        } else {
            match feed(board, &mut sensor, &mut input, row, (w, h), stamp) {
                Some(fed) => (fed.due, fed),
                None => {
                    return *failed = fail(paths.rows, What::Text("a frame's rows are cut short"))
                }
            }
        };
        // The message's encoding is the frame's too (counted); writing it out is the UART's.
        let report = sensor.report().filter(|_| due);
        let mut uart_frame = [0u8; uart::MAX_FRAME];
        let t = board.now();
        let encoded = link.encode(report, &mut uart_frame);
        let encode = board.now().saturating_sub(t);
        let Some(bytes) = write_frame(&mut output, &uart_frame, encoded) else {
            return *failed = fail(paths.out, What::Text("a profile did not encode or write"));
        };
        let freeze = report.and_then(|r| r.profile.freeze_row);
        let band = sensor.band_table().map_or(0, |(_, b)| b.num);
        fed.print(
            board,
            (frames, sensor.last_kind(), band),
            (encode, bytes),
            freeze,
        );
        frames += 1;
    }
    while let Some(report) = sensor.flush() {
        if !link.send(&mut output, Some(report)) {
            return *failed = fail(paths.out, What::Text("a profile did not encode or write"));
        }
    }
    let c = sensor.counts();
    board.line(format_args!(
        "weld frames={} profiles={} measured={} locking={} whole={} windows={} relocks={}",
        frames, link.sent, link.measured, c.locking, c.whole, c.windows, c.relocks
    ));
}

/// Parse the image and build the sensor on the caller's tables and arena: the sensor, the
/// image's checksum and the arena's bytes.
fn boot<'a>(
    bytes: &[u8],
    left: &'a mut [i16],
    right: &'a mut [i16],
    arena: &'a mut [u64],
) -> Result<(WeldSensor<'a>, u32, usize), What> {
    let img = SensorImage::parse(bytes).map_err(What::Image)?;
    let cfg = SensorConfig::from_image(&img).map_err(What::Image)?;
    let entries = cfg.shape.entries();
    let (Some(left), Some(right)) = (left.get_mut(..entries), right.get_mut(..entries)) else {
        return Err(What::Text(
            "remap tables larger than the firmware's TABLE_MAX",
        ));
    };
    let tl = img.left_table_into(left).map_err(What::Image)?;
    let tr = img.right_table_into(right).map_err(What::Image)?;
    let memory = cfg.memory(&tl, &tr).map_err(What::Sensor)?;
    let Some(arena) = arena.get_mut(..memory.arena_words()) else {
        return Err(What::Text(
            "the sensor's arena is larger than the firmware's ARENA_WORDS",
        ));
    };
    let sensor = WeldSensor::new(cfg, tl, tr, arena).map_err(What::Sensor)?;
    Ok((sensor, img.checksum(), memory.arena_words() * 8))
}

/// What one fed frame took (a skipped frame: its skip as the finish, no rows).
struct Fed {
    rows: u64,
    row_max: u64,
    finish: u64,
    refused: usize,
    due: bool,
    calls: usize,
    /// The raw rows the frame read; the others were skipped, as a camera interface that crops
    /// the frame to these leaves them out.
    needed: (usize, usize),
}

impl Fed {
    fn skipped(spent: u64) -> Self {
        Self {
            rows: 0,
            row_max: 0,
            finish: spent,
            refused: 0,
            due: false,
            calls: 1,
            needed: (0, 0),
        }
    }

    /// The frame's line: its counts, the band's disparities (0 before a lock), the message's
    /// encoding (one more call) and its UART bytes, and the freeze row of the profile it sent
    /// (-1 for none).
    fn print<B: Board>(
        &self,
        board: &mut B,
        (frame, kind, band): (u32, FrameKind, u16),
        (encode, bytes): (u64, usize),
        freeze: Option<u16>,
    ) {
        let kind = if self.calls == 1 {
            "skipped"
        } else {
            kind_name(kind)
        };
        board.line(format_args!(
            "frame {} kind={} calls={} instructions={} rows={} row_max={} finish={} encode={} sent={} refused={} freeze={} band={} needed={}..{}",
            frame,
            kind,
            self.calls + 1,
            self.rows + self.finish + encode,
            self.rows,
            self.row_max,
            self.finish,
            encode,
            bytes,
            self.refused,
            freeze.map_or(-1, i32::from),
            band,
            self.needed.0,
            self.needed.1,
        ));
    }
}

/// Push one frame's rows from the file; `None` if the file ends part way.
fn feed<B: Board>(
    board: &mut B,
    sensor: &mut WeldSensor<'_>,
    input: &mut B::File,
    row: &mut [u8],
    (w, h): (usize, usize),
    stamp: Stamp,
) -> Option<Fed> {
    let (mut rows, mut row_max, mut refused) = (0u64, 0u64, 0usize);
    let mut frame = sensor.start_frame(stamp);
    let mut needed = 0..0;
    for y in 0..h {
        if !input.read_exact(row)? {
            return None;
        }
        let (l, r) = row.split_at(w);
        let t = board.now();
        // Found once (the first row's work), then kept by the frame.
        needed = frame.raw_rows_needed();
        let taken = if needed.contains(&y) {
            frame.push_row(l, r)
        } else {
            frame.skip_row()
        };
        refused += usize::from(taken.is_err());
        let spent = board.now().saturating_sub(t);
        rows += spent;
        row_max = row_max.max(spent);
    }
    let t = board.now();
    let due = frame.finish().is_some();
    let finish = board.now().saturating_sub(t);
    Some(Fed {
        rows,
        row_max,
        finish,
        refused,
        due,
        calls: h + 1,
        needed: (needed.start, needed.end),
    })
}

/// The wire's sending end: each report's profile, UART-framed.
#[derive(Default)]
struct Link {
    sent: usize,
    measured: usize,
}

impl Link {
    /// Send the report's profile, if any; false if it did not encode or write.
    fn send(&mut self, file: &mut impl HostFile, report: Option<&Report>) -> bool {
        let mut frame = [0u8; uart::MAX_FRAME];
        let encoded = self.encode(report, &mut frame);
        write_frame(file, &frame, encoded).is_some()
    }

    /// The report's UART frame into `frame`: its length (0 without a report), `None` if it
    /// does not encode.
    fn encode(&mut self, report: Option<&Report>, frame: &mut [u8]) -> Option<usize> {
        let Some(report) = report else {
            return Some(0);
        };
        let mut message = [0u8; Profile::MAX_LEN];
        let n = report.profile.encode(&mut message).ok()?;
        let n = uart::encode(message.get(..n)?, frame).ok()?;
        self.sent += 1;
        self.measured += usize::from(report.profile.width_um.is_some());
        Some(n)
    }
}

/// Write the first `encoded` bytes of `frame` (an [`Link::encode`] result) to `file`: how many,
/// or `None` if it did not encode or write.
fn write_frame(file: &mut impl HostFile, frame: &[u8], encoded: Option<usize>) -> Option<usize> {
    let bytes = frame.get(..encoded?)?;
    (bytes.is_empty() || file.write_all(bytes)).then_some(bytes.len())
}

/// The rows file's header: magic, version and the raw size the image gives.
fn check_rows_header(input: &mut impl HostFile, size: (usize, usize)) -> Result<(), &'static str> {
    let mut head = [0u8; ROWS_HEADER];
    if input.read_exact(&mut head) != Some(true) {
        return Err("shorter than its header");
    }
    let le = |i: usize| usize::from(u16::from_le_bytes([head[i], head[i + 1]]));
    if head[..4] != ROWS_MAGIC[..] {
        return Err("not a rows file (magic)");
    }
    if le(4) != ROWS_VERSION {
        return Err("rows file version is not 1");
    }
    if (le(8), le(10)) != size {
        return Err("raw size differs from the sensor image's");
    }
    Ok(())
}

/// A frame record's stamp.
fn stamp_of(record: &[u8; ROWS_RECORD]) -> Stamp {
    let mut t = [0u8; 8];
    t.copy_from_slice(&record[8..16]);
    let mut p = [0u8; 8];
    p.copy_from_slice(&record[16..24]);
    Stamp {
        timestamp_us: (record[1] & 1 != 0).then(|| u64::from_le_bytes(t)),
        position_mm: (record[1] & 2 != 0).then(|| f64::from_le_bytes(p)),
    }
}

fn kind_name(kind: FrameKind) -> &'static str {
    match kind {
        FrameKind::Locking => "locking",
        FrameKind::Survey => "survey",
        FrameKind::Whole => "whole",
        FrameKind::Window => "window",
        FrameKind::Skipped => "skipped",
    }
}

/// Read a whole file into `buf`; gives its length.
fn read_file<B: Board>(board: &mut B, path: &str, buf: &mut [u8]) -> Result<usize, &'static str> {
    let mut f = board.open(path).ok_or("cannot open")?;
    let mut n = 0;
    loop {
        let rest = buf
            .get_mut(n..)
            .filter(|r| !r.is_empty())
            .ok_or("larger than the firmware's buffer")?;
        match f.read(rest) {
            Some(0) => return Ok(n),
            Some(k) => n += k,
            None => return Err("read failed"),
        }
    }
}
