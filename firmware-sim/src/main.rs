//! `weldstereo-sim`: the cycle-budget simulator's command line.

use clap::{ArgMatches, Args, CommandFactory, FromArgMatches, Parser, Subcommand, ValueEnum};
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use weldstereo_core::quality::SpecSource;
use weldstereo_core::sensor::image::SensorImage;
use weldstereo_host::config::{merge, Config, DEFAULT_BAUD, DEFAULT_CAN_BITRATE};
use weldstereo_sim::board::{Board, SHIPPED};
use weldstereo_sim::counts::Session;
use weldstereo_sim::model::{simulate, sweep_fps, Report, Setup, Split};
use weldstereo_sim::{counts, firmware, vectors};

#[derive(Parser)]
#[command(
    name = "weldstereo-sim",
    version,
    about = "Can a board run a weldstereo configuration? Cycle budget, latency, RAM, link",
    args_conflicts_with_subcommands = true
)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
    #[command(flatten)]
    sim: SimArgs,
}

#[derive(Subcommand)]
enum Command {
    /// The highest frame rate each board holds.
    Sweep(SweepArgs),
    /// Per-stage rows of the core's self-test frame, for an HDL test bench.
    Vectors {
        /// Output folder.
        #[arg(long)]
        out: PathBuf,
    },
    /// Print the host's self-test checksums and verdict (the lines the firmware prints).
    Selftest {
        /// The spec to judge the built-in section against, as the firmware built with
        /// `WELDSTEREO_SPEC=FILE` does (default: the firmware's `spec.toml`).
        #[arg(long, value_name = "FILE")]
        spec: Option<PathBuf>,
    },
    /// Check the firmware's QEMU output: checksums equal to the host's, instruction counts
    /// within 3 % of the board file's.
    CheckFirmware {
        /// The firmware's output (`cargo run --release` in firmware-sim/firmware).
        #[arg(long)]
        output: PathBuf,
        /// The board whose calibration to check.
        #[arg(long, default_value = "cortex-m4f-180")]
        board: String,
        /// The spec the firmware was built with (`WELDSTEREO_SPEC`; default: its `spec.toml`).
        #[arg(long, value_name = "FILE")]
        spec: Option<PathBuf>,
    },
    /// The weld firmware's counts file (docs/firmware.md): its frames' lines, from its output
    /// and the TCG plugin's marker log, the rows of the last frame of each kind and the stages
    /// of the profiled frames.
    Counts {
        /// The weld firmware's output.
        #[arg(long)]
        output: PathBuf,
        /// The `weldstereo-icount` plugin's log.
        #[arg(long)]
        marks: Option<PathBuf>,
        /// The frames the plugin profiled (`from=`/`to=`), as `A..B`.
        #[arg(long, value_name = "A..B")]
        profiled: Option<String>,
        /// The plugin's log of another run of the same program profiling other frames (the
        /// whole frame's), whose stages are added.
        #[arg(long, value_name = "FILE", requires = "profile_frames")]
        profile: Option<PathBuf>,
        /// The frames `--profile` profiled, as `A..B`.
        #[arg(long, value_name = "A..B", requires = "profile")]
        profile_frames: Option<String>,
    },
    /// Check a fresh counts file against a shipped one (or another file): the same frames,
    /// each frame's instructions, rows and end within 3 %.
    CheckCounts {
        /// The fresh counts file (`weld-on-qemu.sh` writes OUTDIR/counts-<target>.txt).
        #[arg(long)]
        measured: PathBuf,
        /// The shipped counts (a target's name) or a counts file.
        #[arg(long)]
        counts: String,
    },
}

/// The `--spec` file, or the firmware's default spec.
fn load_spec(path: Option<&Path>) -> Result<SpecSource, String> {
    let Some(path) = path else {
        return firmware::spec(firmware::DEFAULT_SPEC);
    };
    let text = std::fs::read_to_string(path)
        .map_err(|e| format!("{}: cannot read: {e}", path.display()))?;
    firmware::spec(&text).map_err(|e| format!("{}: {e}", path.display()))
}

#[derive(Args, Clone)]
struct SimArgs {
    /// A sensor configuration file, as `weldstereo run --config` reads (README): its camera
    /// size (checked against the counts'), rate and blanking, `[matcher]` line buffer and
    /// `[link]` give the defaults of the options below, which win over it when given.
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// A shipped board (cortex-m7-600, cortex-m4f-180, a53-dual-1200, riscv-mcu-160,
    /// fpga-pipeline), a board .toml, or `all`.
    #[arg(long, default_value = "all")]
    board: String,
    /// Only `mock`: the counts were measured on the mock session.
    #[arg(long, default_value = "mock")]
    source: String,
    /// The sensor image the counts must have been measured with (`weldstereo calib export`);
    /// a different image is an error (measure it with firmware-sim/weld-on-qemu.sh).
    #[arg(long, value_name = "IMAGE")]
    sensor: Option<PathBuf>,
    /// Play these counts instead of the board's: a shipped target's name or a counts file.
    #[arg(long, value_name = "NAME|FILE")]
    counts: Option<String>,
    /// Frames per second.
    #[arg(long, default_value_t = 30.0)]
    fps: f64,
    /// Vertical blanking, rows.
    #[arg(long, default_value_t = 45)]
    v_blank: usize,
    /// Raw row pairs buffered for core 0; a row that finds them all waiting is dropped.
    #[arg(long, default_value_t = 80)]
    line_buffer: usize,
    /// UART baud rate of the profile link.
    #[arg(long, default_value_t = 921_600)]
    baud: u32,
    /// Send on classic CAN at this bit rate instead of the UART.
    #[arg(long)]
    can_bitrate: Option<u32>,
    /// Two-core CPU boards: `costs` (core 0 rectifies and computes the costs, core 1
    /// aggregates, selects and measures), `measure` (core 1 runs only the frame's end) or
    /// `rectify` (core 0 only rectifies).
    #[arg(long, value_enum, default_value = "costs")]
    split: SplitArg,
    /// Rows the FIFO between the cores holds (core 0 waits when it is full).
    #[arg(long, default_value_t = 16)]
    fifo_rows: usize,
    /// JSON instead of text.
    #[arg(long)]
    json: bool,
    /// The `--config` file's camera size, if it gives one (checked against the counts').
    #[arg(skip)]
    camera: (Option<usize>, Option<usize>),
}

#[derive(Args)]
struct SweepArgs {
    #[command(flatten)]
    sim: SimArgs,
}

#[derive(Clone, Copy, ValueEnum)]
enum SplitArg {
    Measure,
    Rectify,
    Costs,
}

fn boards(name: &str) -> Result<Vec<Board>, String> {
    if name == "all" {
        SHIPPED.iter().map(|(n, _)| Board::load(n)).collect()
    } else {
        Ok(vec![Board::load(name)?])
    }
}

/// `a` with the `--config` file's values where the command line (`m`) gave none.
fn with_config(a: &SimArgs, m: &ArgMatches) -> Result<SimArgs, String> {
    let Some(path) = &a.config else {
        return Ok(a.clone());
    };
    let c = Config::load(path).map_err(|e| e.to_string())?;
    let mut a = a.clone();
    a.camera = (c.camera.width, c.camera.height);
    merge(m, "fps", &mut a.fps, c.camera.fps.as_ref());
    merge(m, "v_blank", &mut a.v_blank, c.camera.v_blank_rows.as_ref());
    merge(
        m,
        "line_buffer",
        &mut a.line_buffer,
        c.matcher.line_buffer.as_ref(),
    );
    // The host's link: its UART at its baud rate (the host's default when the file has none),
    // or classic CAN when the file names a CAN interface.
    let link = &c.link;
    if link.uart.is_some() || link.baud.is_some() {
        merge(
            m,
            "baud",
            &mut a.baud,
            Some(&link.baud.unwrap_or(DEFAULT_BAUD)),
        );
    }
    if link.can.is_some() {
        let bitrate = link.can_bitrate.unwrap_or(DEFAULT_CAN_BITRATE);
        merge(m, "can_bitrate", &mut a.can_bitrate, Some(&Some(bitrate)));
    }
    Ok(a)
}

fn setup(a: &SimArgs) -> Result<Setup, String> {
    if a.source != "mock" {
        return Err(format!("--source: `{}` is not mock", a.source));
    }
    Ok(Setup {
        fps: a.fps,
        v_blank: a.v_blank,
        line_buffer: a.line_buffer,
        baud: a.baud,
        can_bitrate: a.can_bitrate,
        split: match a.split {
            SplitArg::Measure => Split::Measure,
            SplitArg::Rectify => Split::Rectify,
            SplitArg::Costs => Split::Costs,
        },
        fifo_rows: a.fifo_rows.max(1),
    })
}

/// The counts `b` plays (or `--counts`), checked against `--sensor` and the config's camera.
fn session(a: &SimArgs, b: &Board) -> Result<Session, String> {
    let c = counts::shipped(a.counts.as_deref().unwrap_or(&b.counts))?;
    if let Some(path) = &a.sensor {
        let bytes =
            std::fs::read(path).map_err(|e| format!("{}: cannot read: {e}", path.display()))?;
        let img = SensorImage::parse(&bytes).map_err(|e| format!("{}: {e}", path.display()))?;
        if img.checksum() != c.image {
            return Err(format!(
                "{}: image {:08x}, but the counts were measured on {:08x}: measure it with firmware-sim/weld-on-qemu.sh and pass --counts",
                path.display(),
                img.checksum(),
                c.image
            ));
        }
    }
    for (name, want, have) in [
        ("width", a.camera.0, c.raw.0),
        ("height", a.camera.1, c.raw.1),
    ] {
        if want.is_some_and(|w| w != have) {
            return Err(format!(
                "--config: camera {name} {}, but the counts were measured at {}x{}",
                want.unwrap_or(0),
                c.raw.0,
                c.raw.1
            ));
        }
    }
    Ok(c)
}

fn text(r: &Report) -> String {
    let util: Vec<String> = r
        .utilisation
        .iter()
        .map(|u| format!("{:.1} %", u * 100.0))
        .collect();
    let mut s = format!(
        "{}: {} ({} counts, image {}, {}x{} at {} fps)\n  utilisation {}; FIFO high water {} rows; dropped rows {}\n  freeze line to message sent {:.2} ms; lock-on {:.0} ms; a whole frame (after lock-on or a miss) {:.1} ms\n  RAM {} of {} bytes; link {:.1} % busy",
        r.board,
        r.verdict,
        r.counts,
        r.image,
        r.raw.0,
        r.raw.1,
        r.setup.fps,
        util.join(" / "),
        r.fifo_high_water,
        r.dropped_rows,
        r.freeze_to_sent_ms,
        r.lock_on_ms,
        r.whole_frame_ms,
        r.ram_needed,
        r.ram_board,
        r.link_utilisation * 100.0
    );
    for f in &r.frames {
        s.push_str(&format!(
            "\n  {} frame: {:.1} M instructions (a row at most {:.2} M), {:.1} ms on its busiest core, freeze line to sent {:.1} ms, {} rows dropped",
            f.kind,
            f.instructions as f64 / 1e6,
            f.row_max as f64 / 1e6,
            f.busy_ms,
            f.freeze_to_sent_ms,
            f.dropped_rows
        ));
    }
    for why in &r.reasons {
        s.push_str(&format!("\n  - {why}"));
    }
    s
}

fn run(cli: Cli, m: &ArgMatches) -> Result<(), String> {
    match cli.command {
        None => {
            let sim = with_config(&cli.sim, m)?;
            let s = setup(&sim)?;
            let mut reports = Vec::new();
            for b in boards(&sim.board)? {
                reports.push(simulate(&b, &session(&sim, &b)?, &s)?);
            }
            if sim.json {
                println!(
                    "{}",
                    serde_json::to_string_pretty(&reports).map_err(|e| e.to_string())?
                );
            } else {
                for r in &reports {
                    println!("{}", text(r));
                }
            }
        }
        Some(Command::Sweep(mut a)) => {
            if let Some(sub) = m.subcommand_matches("sweep") {
                a.sim = with_config(&a.sim, sub)?;
            }
            let s = setup(&a.sim)?;
            let mut out = Vec::new();
            for b in boards(&a.sim.board)? {
                let c = session(&a.sim, &b)?;
                let max = sweep_fps(&b, &c, &s);
                let r = simulate(&b, &c, &s)?;
                let ram = if r.ram_needed <= r.ram_board {
                    "fits"
                } else {
                    "does not fit"
                };
                out.push(serde_json::json!({
                    "board": b.name,
                    "max_fps": max,
                    "ram": format!("{} of {} bytes: {ram}", r.ram_needed, r.ram_board),
                }));
            }
            if a.sim.json {
                println!(
                    "{}",
                    serde_json::to_string_pretty(&out).map_err(|e| e.to_string())?
                );
            } else {
                for o in &out {
                    let fps = o["max_fps"]
                        .as_f64()
                        .map_or("none".into(), |f| format!("{f} fps"));
                    println!(
                        "{}: keeps up to {fps}; RAM {}",
                        o["board"].as_str().unwrap_or(""),
                        o["ram"].as_str().unwrap_or("")
                    );
                }
            }
        }
        Some(Command::Vectors { out }) => {
            vectors::write(&out)?;
            println!("golden vectors in {}", out.display());
        }
        Some(Command::Selftest { spec }) => {
            let source = load_spec(spec.as_deref())?;
            println!("{}", firmware::host_line()?);
            println!("{}", firmware::verdict_line(&source)?);
        }
        Some(Command::CheckFirmware {
            output,
            board,
            spec,
        }) => {
            let source = load_spec(spec.as_deref())?;
            let text = std::fs::read_to_string(&output)
                .map_err(|e| format!("{}: cannot read: {e}", output.display()))?;
            let board = Board::load(&board)?;
            println!("{}", firmware::check(&text, &board, 0.03, &source)?);
        }
        Some(Command::Counts {
            output,
            marks,
            profiled,
            profile,
            profile_frames,
        }) => {
            let text = read(&output)?;
            let mut c = counts::parse(&text).map_err(|e| format!("{}: {e}", output.display()))?;
            let profiled = profiled
                .as_deref()
                .map(|v| frames_range(v, "--profiled"))
                .transpose()?;
            if let Some(m) = &marks {
                counts::with_marks(&mut c, &read(m)?, profiled)
                    .map_err(|e| format!("{}: {e}", m.display()))?;
            }
            if let (Some(p), Some(frames)) = (&profile, &profile_frames) {
                counts::add_profile(&mut c, &read(p)?, frames_range(frames, "--profile-frames")?)
                    .map_err(|e| format!("{}: {e}", p.display()))?;
            }
            print!("{c}");
        }
        Some(Command::CheckCounts { measured, counts }) => {
            let fresh = counts::parse(&read(&measured)?)
                .map_err(|e| format!("{}: {e}", measured.display()))?;
            let file = counts::shipped(&counts)?;
            let n = counts::check(&fresh, &file, 0.03).map_err(|e| {
                format!(
                    "{}: the counts moved more than 3 % from {counts} (update firmware-sim/counts if intended): {e}",
                    measured.display()
                )
            })?;
            println!("{}: {n} frames within 3 % of {counts}", measured.display());
        }
    }
    Ok(())
}

fn read(p: &Path) -> Result<String, String> {
    std::fs::read_to_string(p).map_err(|e| format!("{}: cannot read: {e}", p.display()))
}

/// `A..B` as frame numbers.
fn frames_range(v: &str, option: &str) -> Result<std::ops::Range<u32>, String> {
    let bad = || format!("{option}: `{v}` is not A..B");
    let (a, b) = v.split_once("..").ok_or_else(bad)?;
    Ok(a.parse().map_err(|_| bad())?..b.parse().map_err(|_| bad())?)
}

/// End quietly when the reader of stdout goes away (`... | head`), as command-line tools do,
/// instead of panicking in `println!`: Rust ignores SIGPIPE, so a write to a closed pipe fails.
fn quiet_on_closed_pipe() {
    // SAFETY: restores the default action of one signal, before any thread is started.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
}

fn main() -> ExitCode {
    quiet_on_closed_pipe();
    let m = Cli::command().get_matches();
    let cli = match Cli::from_arg_matches(&m) {
        Ok(cli) => cli,
        Err(e) => e.exit(),
    };
    match run(cli, &m) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("weldstereo-sim: error: {e}");
            ExitCode::from(2)
        }
    }
}
