//! Board profiles: TOML files, five shipped, more from the user.

use serde::{Deserialize, Serialize};

/// What a board is made of, and what one operation of the core costs on it.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Board {
    /// Short name (`--board`).
    pub name: String,
    /// What it is.
    pub description: String,
    /// `cpu`: the core runs as software; `fpga`: the matcher runs in fabric at the pixel
    /// clock, the profile on an attached CPU.
    pub kind: Kind,
    /// CPU clock (FPGA: the fabric's clock), MHz.
    pub clock_mhz: f64,
    /// CPU cores.
    pub cores: u32,
    /// RAM for the core's buffers (FPGA: block RAM), KiB.
    pub ram_kib: u64,
    /// Instructions per pixel of a matched row (census, selection, subpixel, checks, median).
    #[serde(default)]
    pub instructions_per_pixel: f64,
    /// Instructions per cost cell (pixel x disparity: Hamming cost and SGM paths).
    #[serde(default)]
    pub instructions_per_cell: f64,
    /// Instructions of one cross-section's measures.
    pub instructions_per_profile: f64,
    /// Instructions per rectified pixel pair (both cameras' remap and interpolation).
    #[serde(default)]
    pub instructions_per_rectified_pixel: f64,
    /// Instructions of the section stage on the self-test's weld frame (192 x 96, streamed
    /// row by row to its measures); the firmware's boards check it, the model does not use it.
    #[serde(default)]
    pub instructions_per_section: f64,
    /// Cycles per instruction (an assumption per board, see its file).
    pub cycles_per_instruction: f64,
    /// FPGA: disparities computed per fabric clock.
    #[serde(default)]
    pub disparity_units: u32,
    /// FPGA: the attached CPU's clock for the profile, MHz.
    #[serde(default)]
    pub cpu_clock_mhz: f64,
}

/// How the core runs on a board.
#[derive(Clone, Copy, Debug, Deserialize, Serialize, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum Kind {
    /// Software on CPU cores.
    Cpu,
    /// The matcher in FPGA fabric.
    Fpga,
}

/// The shipped boards.
pub const SHIPPED: [(&str, &str); 5] = [
    (
        "cortex-m7-600",
        include_str!("../boards/cortex-m7-600.toml"),
    ),
    (
        "cortex-m4f-180",
        include_str!("../boards/cortex-m4f-180.toml"),
    ),
    (
        "a53-dual-1200",
        include_str!("../boards/a53-dual-1200.toml"),
    ),
    (
        "riscv-mcu-160",
        include_str!("../boards/riscv-mcu-160.toml"),
    ),
    (
        "fpga-pipeline",
        include_str!("../boards/fpga-pipeline.toml"),
    ),
];

impl Board {
    /// A shipped board by name, or a board file.
    ///
    /// ```
    /// use weldstereo_sim::board::Board;
    /// assert_eq!(Board::load("cortex-m7-600").unwrap().clock_mhz, 600.0);
    /// assert!(Board::load("no-such-board").unwrap_err().contains("cortex-m7-600"));
    /// ```
    pub fn load(name_or_path: &str) -> Result<Self, String> {
        let (origin, text) = match SHIPPED.iter().find(|(n, _)| *n == name_or_path) {
            Some((n, t)) => (format!("board {n}"), t.to_string()),
            None if name_or_path.ends_with(".toml") => (
                name_or_path.to_string(),
                std::fs::read_to_string(name_or_path)
                    .map_err(|e| format!("{name_or_path}: cannot read: {e}"))?,
            ),
            None => {
                let names: Vec<&str> = SHIPPED.iter().map(|(n, _)| *n).collect();
                return Err(format!(
                    "--board: `{name_or_path}` is not a shipped board ({}) or a .toml file",
                    names.join(", ")
                ));
            }
        };
        let b: Board = toml::from_str(&text).map_err(|e| {
            let first = e.to_string();
            format!("{origin}: {}", first.lines().next().unwrap_or(""))
        })?;
        b.check().map_err(|e| format!("{origin}: {e}"))?;
        Ok(b)
    }

    fn check(&self) -> Result<(), String> {
        let positive = [
            ("clock_mhz", self.clock_mhz),
            ("cycles_per_instruction", self.cycles_per_instruction),
            ("instructions_per_profile", self.instructions_per_profile),
        ];
        for (name, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return Err(format!("{name} = {v} must be positive"));
            }
        }
        if self.cores == 0 {
            return Err("cores must be at least 1".into());
        }
        match self.kind {
            Kind::Cpu
                if !(self.instructions_per_pixel > 0.0 && self.instructions_per_cell > 0.0) =>
            {
                Err("a cpu board needs instructions_per_pixel and instructions_per_cell".into())
            }
            Kind::Fpga if self.disparity_units == 0 || self.cpu_clock_mhz <= 0.0 => {
                Err("an fpga board needs disparity_units and cpu_clock_mhz".into())
            }
            _ => Ok(()),
        }
    }
}
