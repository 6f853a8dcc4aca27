//! A QEMU TCG plugin: every executed guest instruction is counted (an inline add on each
//! instruction, so a block left part way counts only what ran), and each time an instruction at
//! one of the marker addresses runs, the count so far is logged as a line `INDEX COUNT` (INDEX
//! the marker's place in the `mark` list). At exit it logs `total COUNT`.
//!
//! `qemu-aarch64 -plugin target/release/libweldstereo_icount.so,mark=0x4001f0,mark=0x400200,out=FILE PROGRAM`
//!
//! A profile too, with `symbols=FILE` (`nm -S --defined-only PROGRAM` output: address, size,
//! type, name): every instruction is also counted to the function it lies in, and at exit the
//! functions' counts are logged, most first, as `fn COUNT NAME`, between the marks numbered
//! `from=N` and `to=M` (the N-th and M-th marker lines, from 0; default the whole run).
//!
//! Against QEMU 7.2's C plugin API (version 1; Debian's `qemu-user` and `qemu-system-*` export
//! it and ship no plugins). The counts depend only on the guest's instructions: two runs of the
//! same program on the same input log the same lines.

use std::ffi::{c_char, c_int, c_uint, c_void, CStr};
use std::fs::File;
use std::io::{BufWriter, Write};
use std::sync::Mutex;

type PluginId = u64;
#[repr(C)]
struct Tb {
    _private: [u8; 0],
}
#[repr(C)]
struct Insn {
    _private: [u8; 0],
}

/// `QEMU_PLUGIN_INLINE_ADD_U64`.
const INLINE_ADD_U64: c_int = 0;
/// `QEMU_PLUGIN_CB_NO_REGS`.
const CB_NO_REGS: c_int = 0;

extern "C" {
    fn qemu_plugin_register_vcpu_tb_trans_cb(id: PluginId, cb: extern "C" fn(PluginId, *mut Tb));
    fn qemu_plugin_register_atexit_cb(
        id: PluginId,
        cb: extern "C" fn(PluginId, *mut c_void),
        userdata: *mut c_void,
    );
    fn qemu_plugin_tb_n_insns(tb: *const Tb) -> usize;
    fn qemu_plugin_tb_get_insn(tb: *const Tb, idx: usize) -> *mut Insn;
    fn qemu_plugin_insn_vaddr(insn: *const Insn) -> u64;
    fn qemu_plugin_register_vcpu_insn_exec_inline(
        insn: *mut Insn,
        op: c_int,
        ptr: *mut c_void,
        imm: u64,
    );
    fn qemu_plugin_register_vcpu_insn_exec_cb(
        insn: *mut Insn,
        cb: extern "C" fn(c_uint, *mut c_void),
        flags: c_int,
        userdata: *mut c_void,
    );
}

/// The plugin API version this plugin is written against.
#[no_mangle]
pub static qemu_plugin_version: c_int = 1;

/// Instructions executed: QEMU's inline add writes it from translated code.
static mut COUNT: u64 = 0;

struct State {
    marks: Vec<u64>,
    out: BufWriter<File>,
    /// The profile's functions: start, end, name; sorted by start.
    symbols: Vec<(u64, u64, String)>,
    /// Each function's count (the translated code adds to them).
    per_symbol: Box<[u64]>,
    /// Marker lines logged so far.
    logged: usize,
    /// The profile's window of marker lines, and the counts at its start and end.
    window: (usize, usize),
    at_from: Option<Vec<u64>>,
    at_to: Option<Vec<u64>>,
}

static STATE: Mutex<Option<State>> = Mutex::new(None);

fn count() -> u64 {
    // SAFETY: a plain read of the counter the translated code adds to; the guest programs this
    // counts run on one vCPU, so nothing writes it while a callback runs.
    unsafe { core::ptr::addr_of!(COUNT).read_volatile() }
}

extern "C" fn on_mark(_vcpu: c_uint, userdata: *mut c_void) {
    let index = userdata as usize;
    if let Ok(mut s) = STATE.lock() {
        if let Some(s) = s.as_mut() {
            let _ = writeln!(s.out, "{index} {}", count());
            if s.logged == s.window.0 {
                s.at_from = Some(s.per_symbol.to_vec());
            }
            if s.logged == s.window.1 {
                s.at_to = Some(s.per_symbol.to_vec());
            }
            s.logged += 1;
        }
    }
}

/// The profile's function holding `at`, if any.
fn symbol_of(symbols: &[(u64, u64, String)], at: u64) -> Option<usize> {
    let i = symbols.partition_point(|s| s.0 <= at).checked_sub(1)?;
    (at < symbols[i].1).then_some(i)
}

extern "C" fn on_translate(_id: PluginId, tb: *mut Tb) {
    let Ok(mut guard) = STATE.lock() else { return };
    let Some(state) = guard.as_mut() else { return };
    let marks = &state.marks;
    // SAFETY: `tb` is the block QEMU is translating, valid for this callback; each instruction
    // handle it gives is too, and the counter is a static that outlives every block.
    unsafe {
        for i in 0..qemu_plugin_tb_n_insns(tb) {
            let insn = qemu_plugin_tb_get_insn(tb, i);
            let at = qemu_plugin_insn_vaddr(insn);
            if let Some(k) = marks.iter().position(|&m| m == at) {
                qemu_plugin_register_vcpu_insn_exec_cb(insn, on_mark, CB_NO_REGS, k as *mut c_void);
            }
            qemu_plugin_register_vcpu_insn_exec_inline(
                insn,
                INLINE_ADD_U64,
                core::ptr::addr_of_mut!(COUNT).cast(),
                1,
            );
            if let Some(k) = symbol_of(&state.symbols, at) {
                // The counters live in a boxed slice that is never reallocated.
                let slot: *mut u64 = &mut state.per_symbol[k];
                qemu_plugin_register_vcpu_insn_exec_inline(insn, INLINE_ADD_U64, slot.cast(), 1);
            }
        }
    }
}

extern "C" fn on_exit(_id: PluginId, _userdata: *mut c_void) {
    if let Ok(mut s) = STATE.lock() {
        if let Some(mut s) = s.take() {
            let _ = writeln!(s.out, "total {}", count());
            if !s.symbols.is_empty() {
                let end = s.at_to.take().unwrap_or_else(|| s.per_symbol.to_vec());
                let start = s.at_from.take().unwrap_or_else(|| vec![0; end.len()]);
                let mut rows: Vec<(u64, &str)> = s
                    .symbols
                    .iter()
                    .zip(end.iter().zip(&start))
                    .map(|((_, _, name), (e, b))| (e - b, name.as_str()))
                    .filter(|r| r.0 > 0)
                    .collect();
                rows.sort_by_key(|r| core::cmp::Reverse(r.0));
                for (n, name) in rows {
                    let _ = writeln!(s.out, "fn {n} {name}");
                }
            }
            let _ = s.out.flush();
        }
    }
}

fn parse(args: &[&str]) -> Result<State, String> {
    let mut marks = Vec::new();
    let mut out = None;
    let mut symbols = Vec::new();
    let mut window = (usize::MAX, usize::MAX);
    let index = |v: &str| {
        v.parse::<usize>()
            .map_err(|_| format!("{v}: not a marker line number"))
    };
    for a in args {
        match a.split_once('=') {
            Some(("mark", v)) => {
                let hex = v.trim_start_matches("0x");
                marks.push(
                    u64::from_str_radix(hex, 16)
                        .map_err(|_| format!("mark={v}: not a hex address"))?,
                );
            }
            Some(("out", v)) => out = Some(v.to_string()),
            Some(("from", v)) => window.0 = index(v)?,
            Some(("to", v)) => window.1 = index(v)?,
            Some(("symbols", v)) => symbols = read_symbols(v)?,
            _ => {
                return Err(format!(
                    "{a}: expected mark=0xADDR, out=FILE, symbols=FILE, from=N or to=N"
                ))
            }
        }
    }
    let path = out.ok_or("out=FILE is missing")?;
    let file = File::create(&path).map_err(|e| format!("out={path}: {e}"))?;
    let per_symbol = vec![0; symbols.len()].into_boxed_slice();
    Ok(State {
        marks,
        out: BufWriter::new(file),
        symbols,
        per_symbol,
        logged: 0,
        window,
        at_from: None,
        at_to: None,
    })
}

/// `nm -S --defined-only` lines: address, size, type, name; the text symbols, by address.
fn read_symbols(path: &str) -> Result<Vec<(u64, u64, String)>, String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("symbols={path}: {e}"))?;
    let mut out = Vec::new();
    for line in text.lines() {
        let w: Vec<&str> = line.split_whitespace().collect();
        if let [at, size, kind, name] = w[..] {
            if !kind.eq_ignore_ascii_case("t") {
                continue;
            }
            let hex = |v: &str| u64::from_str_radix(v, 16).ok();
            if let (Some(at), Some(size)) = (hex(at), hex(size)) {
                // A Thumb function's symbol has bit 0 set; its instructions start below.
                let at = at & !1;
                out.push((at, at + size, name.to_string()));
            }
        }
    }
    out.sort();
    Ok(out)
}

/// QEMU's entry point: parse `mark=` and `out=`, register the callbacks.
///
/// # Safety
/// Called by QEMU once, with `argv` holding `argc` NUL-terminated strings.
#[no_mangle]
pub unsafe extern "C" fn qemu_plugin_install(
    id: PluginId,
    _info: *const c_void,
    argc: c_int,
    argv: *const *const c_char,
) -> c_int {
    let n = usize::try_from(argc).unwrap_or(0);
    let args: Vec<&str> = (0..n)
        // SAFETY: QEMU passes `argc` valid C strings.
        .filter_map(|i| unsafe { CStr::from_ptr(*argv.add(i)) }.to_str().ok())
        .collect();
    match parse(&args) {
        Ok(state) => {
            if let Ok(mut s) = STATE.lock() {
                *s = Some(state);
            }
            // SAFETY: registering this plugin's callbacks under the id QEMU gave it.
            unsafe {
                qemu_plugin_register_vcpu_tb_trans_cb(id, on_translate);
                qemu_plugin_register_atexit_cb(id, on_exit, core::ptr::null_mut());
            }
            0
        }
        Err(e) => {
            eprintln!("weldstereo-icount: {e}");
            1
        }
    }
}
