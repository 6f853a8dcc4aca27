//! weldstereo-sim: can a board run the weld sensor at a frame rate, with what latency, headroom
//! and RAM? A model ([`model`]) that plays the weld firmware's instruction counts, measured row
//! by row under QEMU on each board's ISA ([`counts`], `firmware/`, `weld-on-qemu.sh`), against
//! the sensor's row timing; golden vectors for HDL test benches; and the host side of the
//! firmware self-test.

pub mod board;
pub mod counts;
pub mod firmware;
pub mod model;
pub mod vectors;

/// A shipped text by name (`shipped`: name and text), or the file at `name_or_path` when it
/// ends in `ext`: the text and where it came from (`"{what} NAME"` or the path). `option` names
/// the choice in the error.
pub(crate) fn shipped_or_file(
    name_or_path: &str,
    shipped: &[(&str, &str)],
    (what, ext, option): (&str, &str, &str),
) -> Result<(String, String), String> {
    if let Some((n, t)) = shipped.iter().find(|(n, _)| *n == name_or_path) {
        return Ok((format!("{what} {n}"), t.to_string()));
    }
    if name_or_path.ends_with(ext) {
        let text = std::fs::read_to_string(name_or_path)
            .map_err(|e| format!("{name_or_path}: cannot read: {e}"))?;
        return Ok((name_or_path.to_string(), text));
    }
    let names: Vec<&str> = shipped.iter().map(|(n, _)| *n).collect();
    Err(format!(
        "{option}: `{name_or_path}` is not a shipped {what} ({}) or a {ext} file",
        names.join(", ")
    ))
}
