//! A QEMU TCG plugin: every executed guest instruction is counted (an inline add on each
//! instruction, so a block left part way counts only what ran), and each time an instruction at
//! one of the marker addresses runs, the count so far is logged as a line `INDEX COUNT` (INDEX
//! the marker's place in the `mark` list). At exit it logs `total COUNT`.
//!
//! `qemu-aarch64 -plugin target/release/libweldstereo_icount.so,mark=0x4001f0,mark=0x400200,out=FILE PROGRAM`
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
        }
    }
}

extern "C" fn on_translate(_id: PluginId, tb: *mut Tb) {
    let marks = match STATE.lock() {
        Ok(s) => s.as_ref().map(|s| s.marks.clone()).unwrap_or_default(),
        Err(_) => return,
    };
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
        }
    }
}

extern "C" fn on_exit(_id: PluginId, _userdata: *mut c_void) {
    if let Ok(mut s) = STATE.lock() {
        if let Some(mut s) = s.take() {
            let _ = writeln!(s.out, "total {}", count());
            let _ = s.out.flush();
        }
    }
}

fn parse(args: &[&str]) -> Result<State, String> {
    let mut marks = Vec::new();
    let mut out = None;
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
            _ => return Err(format!("{a}: expected mark=0xADDR or out=FILE")),
        }
    }
    let path = out.ok_or("out=FILE is missing")?;
    let file = File::create(&path).map_err(|e| format!("out={path}: {e}"))?;
    Ok(State {
        marks,
        out: BufWriter::new(file),
    })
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
