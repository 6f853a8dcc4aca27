#!/usr/bin/env bash
# The weld sensor as firmware under QEMU on a mock session, against the host (docs/firmware.md):
# `weldstereo run` boots the sensor from a sensor image and writes the raw rows it was fed
# (--rows-out); the firmware replays them on each target and writes the UART frames it would
# send; `weldstereo decode` turns those into profiles.csv rows, which must equal run's, row for
# row, and every target's UART bytes must equal the Cortex-M7's.
#
# usage: firmware-sim/weld-on-qemu.sh WELDSTEREO OUTDIR [FRAMES] [-- calib-export options...]
#
# - Cortex-M7 (mps2-an500, qemu-system-arm -icount shift=3): always; counts by SysTick too.
# - AArch64 and RV32IMAC (qemu-aarch64 / qemu-riscv32 user mode): where their builds exist
#   (cargo build --release --target aarch64-unknown-none --bin weld, and riscv32imac-unknown-
#   none-elf), counted by the weldstereo-icount TCG plugin ($ICOUNT, default the
#   libweldstereo_icount.so beside WELDSTEREO).
# - Every target runs with the plugin: its marker log gives each core call's instructions, and
#   its per-function profile (frames 3 to the last, the window frames) the stages' shares; a
#   second run of the same program profiles the whole frame (frame 2) for that kind's shares.
# Writes OUTDIR/{weld.img,weld.rows,host/,<target>.uart,<target>.txt,counts-<target>.txt}, the
# last the counts file the simulator plays (weldstereo-sim counts; firmware-sim/counts/ holds
# the shipped ones).
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
bin="$(realpath "$1")"
sim="$(dirname "$bin")/weldstereo-sim"
icount="${ICOUNT:-$(dirname "$bin")/libweldstereo_icount.so}"
out="$2"
frames="${3:-10}"
shift $(( $# < 3 ? $# : 3 ))
[ "${1:-}" = "--" ] && shift
elf() { echo "$here/firmware/target/$1/release/weld"; }
[ -x "$(elf thumbv7em-none-eabihf)" ] || { echo "weld-on-qemu: $(elf thumbv7em-none-eabihf): not built (cd firmware-sim/firmware && cargo build --release)" >&2; exit 1; }
rm -rf "$out"
mkdir -p "$out"
cd "$out"
"$bin" calib export --mock --out weld.img "$@"
"$bin" run --sensor weld.img --source mock --frames "$frames" --out host --rows-out weld.rows

compare() { # TARGET: its capture's decoded rows against the host's
    "$bin" decode --uart-capture "$1.uart" --out "$1.csv"
    if diff host/profiles.csv "$1.csv"; then
        echo "weld-on-qemu: $1: the firmware's $(($(wc -l < "$1.csv") - 1)) profiles equal the host's, row for row"
    else
        echo "weld-on-qemu: $1: the firmware's profiles differ from the host's (above: < host, > firmware)" >&2
        exit 1
    fi
}
failed() { cat "$1.txt"; echo "weld-on-qemu: $1: the firmware failed" >&2; exit 1; }

[ -e "$icount" ] || { echo "weld-on-qemu: $icount: the plugin is not built (cargo build -p weldstereo-icount)" >&2; exit 1; }
# The per-function profiles cover frames 3 to the last (the mock's window frames: frame 0
# locks, 1 surveys) and frame 2 (whole): each fed frame makes 2 x (height + 2) marks.
height=$(od -An -tu2 -j10 -N2 weld.rows | tr -d ' ')
marks=$((2 * (height + 2)))
window="from=$((3 * marks)),to=$((frames * marks - 1))"
whole="from=$((2 * marks)),to=$((3 * marks - 1))"
plugin() { # TARGET LOG PROFILE: the plugin's arguments for its ELF (the marker's address without the Thumb bit)
    local mark
    mark=$(nm "$(elf $1)" | awk '$3 == "weld_mark" { print $1 }')
    [ -n "$mark" ] || { echo "weld-on-qemu: $1: no weld_mark symbol" >&2; exit 1; }
    nm -S --defined-only -C "$(elf $1)" > $1.symbols
    echo "$icount,mark=0x$(printf '%x' $((0x$mark & ~1))),out=$2,symbols=$1.symbols,$3"
}
counts() { # TARGET: its counts file, with the window frames' profile and the whole frame's
    "$sim" counts --output $1.txt --marks $1.marks --profiled 3..$frames \
        --profile $1.whole.marks --profile-frames 2..3 > counts-$1.txt
}

t=thumbv7em-none-eabihf
m7() { # LOG PROFILE OUTPUT
    timeout 900 qemu-system-arm -cpu cortex-m7 -machine mps2-an500 -nographic -icount shift=3 \
        -plugin "$(plugin $t $1 $2)" \
        -semihosting-config enable=on,target=native,arg=weld,arg=weld.img,arg=weld.rows,arg=$t.uart \
        -kernel "$(elf $t)" > $3 || failed $t
}
m7 $t.marks "$window" $t.txt
cat $t.txt
compare $t
# The whole frame's profile: the same program again (deterministic), profiling frame 2.
m7 $t.whole.marks "$whole" $t.whole.txt
cmp $t.txt $t.whole.txt
counts $t

for t in aarch64-unknown-none riscv32imac-unknown-none-elf; do
    [ -x "$(elf $t)" ] || { echo "weld-on-qemu: $t: not built, skipped"; continue; }
    case $t in aarch64*) qemu=qemu-aarch64 ;; *) qemu=qemu-riscv32 ;; esac
    timeout 900 $qemu -plugin "$(plugin $t $t.marks "$window")" "$(elf $t)" weld weld.img weld.rows $t.uart > $t.txt || failed $t
    compare $t
    cmp thumbv7em-none-eabihf.uart $t.uart
    echo "weld-on-qemu: $t: UART bytes equal the Cortex-M7's"
    timeout 900 $qemu -plugin "$(plugin $t $t.whole.marks "$whole")" "$(elf $t)" weld weld.img weld.rows $t.uart > $t.whole.txt || failed $t
    cmp $t.txt $t.whole.txt
    counts $t
done
