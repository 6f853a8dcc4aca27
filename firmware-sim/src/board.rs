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
    /// The weld firmware's counts this board plays: the target they were measured on
    /// (`thumbv7em-none-eabihf`, `aarch64-unknown-none`, `riscv32imac-unknown-none-elf`: a
    /// shipped counts file, see [`crate::counts::shipped`]), or a counts file's path.
    pub counts: String,
    /// The self-test frame's instructions per pixel of a matched row (census, selection,
    /// subpixel, checks, median): the Cortex-M boards' regression check
    /// (`weldstereo-sim check-firmware`), not used by the model.
    #[serde(default)]
    pub instructions_per_pixel: f64,
    /// The self-test's instructions per cost cell (pixel x disparity: costs and SGM paths).
    #[serde(default)]
    pub instructions_per_cell: f64,
    /// The self-test's instructions of one cross-section's measures.
    #[serde(default)]
    pub instructions_per_profile: f64,
    /// The self-test's instructions per rectified pixel pair.
    #[serde(default)]
    pub instructions_per_rectified_pixel: f64,
    /// The self-test's instructions of the section stage on its weld frame (192 x 96, streamed
    /// row by row to its measures).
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
        let (origin, text) =
            crate::shipped_or_file(name_or_path, &SHIPPED, ("board", ".toml", "--board"))?;
        let b: Board = toml::from_str(&text).map_err(|e| {
            let at = e.to_string();
            let at = at.lines().next().unwrap_or("");
            format!("{origin}: {at}: {}", e.message())
        })?;
        b.check().map_err(|e| format!("{origin}: {e}"))?;
        Ok(b)
    }

    /// The clock the weld sensor's software runs at, MHz: the CPU's (an FPGA board's
    /// attached CPU).
    pub fn cpu_mhz(&self) -> f64 {
        match self.kind {
            Kind::Cpu => self.clock_mhz,
            Kind::Fpga => self.cpu_clock_mhz,
        }
    }

    fn check(&self) -> Result<(), String> {
        let positive = [
            ("clock_mhz", self.clock_mhz),
            ("cycles_per_instruction", self.cycles_per_instruction),
        ];
        for (name, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return Err(format!("{name} = {v} must be positive"));
            }
        }
        if self.cores == 0 {
            return Err("cores must be at least 1".into());
        }
        if self.counts.is_empty() {
            return Err("counts must name the weld counts the board plays".into());
        }
        match self.kind {
            Kind::Fpga if self.disparity_units == 0 || self.cpu_clock_mhz <= 0.0 => {
                Err("an fpga board needs disparity_units and cpu_clock_mhz".into())
            }
            _ => Ok(()),
        }
    }
}
