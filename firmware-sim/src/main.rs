//! `weldstereo-sim`: the cycle-budget simulator's command line.

use clap::{ArgMatches, Args, CommandFactory, FromArgMatches, Parser, Subcommand, ValueEnum};
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use weldstereo_core::quality::SpecSource;
use weldstereo_host::config::{merge, Config, DEFAULT_BAUD, DEFAULT_CAN_BITRATE};
use weldstereo_sim::board::{Board, SHIPPED};
use weldstereo_sim::model::{simulate, sweep, Report, Setup, Split, Sweep};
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
    /// The highest frame rate, width or disparity range each board holds.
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
    /// The weld firmware's instructions per frame (docs/firmware.md), one `frame` line each:
    /// from its output, with the TCG plugin's marker log where the target does not count them.
    Counts {
        /// The weld firmware's output.
        #[arg(long)]
        output: PathBuf,
        /// The `weldstereo-icount` plugin's log (QEMU user mode: AArch64, RV32).
        #[arg(long)]
        marks: Option<PathBuf>,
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
    /// size, rate and blanking, `[matcher]` band and `[link]` give the defaults of the options
    /// below, which win over it when given.
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// A shipped board (cortex-m7-600, cortex-m4f-180, a53-dual-1200, riscv-mcu-160,
    /// fpga-pipeline), a board .toml, or `all`.
    #[arg(long, default_value = "all")]
    board: String,
    /// Only `mock` (the counts do not depend on the pixels; the mock's weld sets the defaults).
    #[arg(long, default_value = "mock")]
    source: String,
    /// Image width, px.
    #[arg(long, default_value_t = 640)]
    width: usize,
    /// Image height, rows.
    #[arg(long, default_value_t = 480)]
    height: usize,
    /// Frames per second.
    #[arg(long, default_value_t = 30.0)]
    fps: f64,
    /// Disparities of the weld band.
    #[arg(long, default_value_t = 48)]
    disparities: u16,
    /// Rows matched per frame (the weld's row window).
    #[arg(long, default_value_t = 80)]
    rows: usize,
    /// Vertical blanking, rows.
    #[arg(long, default_value_t = 45)]
    v_blank: usize,
    /// Rectified row pairs buffered for core 0; a row that finds it full is dropped.
    #[arg(long, default_value_t = 80)]
    line_buffer: usize,
    /// UART baud rate of the profile link.
    #[arg(long, default_value_t = 921_600)]
    baud: u32,
    /// Send on classic CAN at this bit rate instead of the UART.
    #[arg(long)]
    can_bitrate: Option<u32>,
    /// Profile message size, bytes.
    #[arg(long, default_value_t = 492)]
    profile_bytes: usize,
    /// Two-core CPU boards: `measure` (core 1 measures the section) or `rectify` (core 0
    /// rectifies, core 1 matches and measures).
    #[arg(long, value_enum, default_value = "measure")]
    split: SplitArg,
    /// Rows the FIFO between the cores holds (core 0 waits when it is full).
    #[arg(long, default_value_t = 16)]
    fifo_rows: usize,
    /// JSON instead of text.
    #[arg(long)]
    json: bool,
}

#[derive(Args)]
struct SweepArgs {
    #[command(flatten)]
    sim: SimArgs,
    /// What to sweep.
    #[arg(long, value_enum, default_value = "fps")]
    what: What,
}

#[derive(Clone, Copy, ValueEnum)]
enum SplitArg {
    Measure,
    Rectify,
}

#[derive(Clone, Copy, ValueEnum)]
enum What {
    Fps,
    Width,
    Disparities,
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
    merge(m, "width", &mut a.width, c.camera.width.as_ref());
    merge(m, "height", &mut a.height, c.camera.height.as_ref());
    merge(m, "fps", &mut a.fps, c.camera.fps.as_ref());
    merge(m, "v_blank", &mut a.v_blank, c.camera.v_blank_rows.as_ref());
    merge(
        m,
        "disparities",
        &mut a.disparities,
        c.matcher.disparities.as_ref(),
    );
    merge(m, "rows", &mut a.rows, c.matcher.rows.as_ref());
    merge(
        m,
        "line_buffer",
        &mut a.line_buffer,
        c.matcher.line_buffer.as_ref(),
    );
    merge(
        m,
        "profile_bytes",
        &mut a.profile_bytes,
        c.link.profile_bytes.as_ref(),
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
        width: a.width,
        height: a.height,
        fps: a.fps,
        disparities: a.disparities,
        rows: a.rows,
        v_blank: a.v_blank,
        line_buffer: a.line_buffer,
        profile_bytes: a.profile_bytes,
        baud: a.baud,
        can_bitrate: a.can_bitrate,
        split: match a.split {
            SplitArg::Measure => Split::Measure,
            SplitArg::Rectify => Split::Rectify,
        },
        fifo_rows: a.fifo_rows.max(1),
    })
}

fn text(r: &Report) -> String {
    let util: Vec<String> = r
        .utilisation
        .iter()
        .map(|u| format!("{:.1} %", u * 100.0))
        .collect();
    let mut s = format!(
        "{}: {}\n  matcher {:.0} cycles/row, profile {:.0} cycles; utilisation {}; FIFO high water {} rows\n  worst row latency {:.1} us, freeze line to profile sent {:.2} ms; dropped rows {}\n  RAM {} of {} bytes; link {:.1} % busy",
        r.board,
        r.verdict,
        r.matcher_cycles_per_row,
        r.profile_cycles,
        util.join(" / "),
        r.fifo_high_water,
        r.worst_row_latency_us,
        r.freeze_to_sent_us / 1e3,
        r.dropped_rows,
        r.ram_needed,
        r.ram_board,
        r.link_utilisation * 100.0
    );
    for (stage, c) in &r.stage_cycles_per_row {
        s.push_str(&format!("\n  {stage}: {c:.0} cycles/row"));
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
            let reports: Vec<Report> = boards(&sim.board)?
                .iter()
                .map(|b| simulate(b, &s))
                .collect::<Result<_, _>>()?;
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
            let what = match a.what {
                What::Fps => Sweep::Fps,
                What::Width => Sweep::Width,
                What::Disparities => Sweep::Disparities,
            };
            let mut out = Vec::new();
            for b in boards(&a.sim.board)? {
                out.push(serde_json::json!({ "board": b.name, "max": sweep(&b, &s, what) }));
            }
            if a.sim.json {
                println!(
                    "{}",
                    serde_json::to_string_pretty(&out).map_err(|e| e.to_string())?
                );
            } else {
                for o in &out {
                    println!("{}: {}", o["board"].as_str().unwrap_or(""), o["max"]);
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
        Some(Command::Counts { output, marks }) => {
            let read = |p: &Path| {
                std::fs::read_to_string(p).map_err(|e| format!("{}: cannot read: {e}", p.display()))
            };
            let text = read(&output)?;
            let mut frames =
                counts::parse(&text).map_err(|e| format!("{}: {e}", output.display()))?;
            if let Some(m) = &marks {
                counts::with_marks(&mut frames, &read(m)?)
                    .map_err(|e| format!("{}: {e}", m.display()))?;
            }
            for f in &frames {
                println!("{f}");
            }
        }
    }
    Ok(())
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
