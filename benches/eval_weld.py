#!/usr/bin/env python3
"""Weld-profile accuracy on synthetic sessions the defaults were not tuned on (a tool, not CI).

Each session is a preset with overrides (fresh seeds, fresh bead, pool and rig parameters),
rendered by `weldstereo synth`, measured by `weldstereo run` with default settings and scored
by `weldstereo eval-profiles`. Prints, per measure, the share of frames within the issue's
tolerance over all sessions (an unmeasured frame counts as outside), the error distribution
over all frames, and the per-session shares.

    cargo build --release -p weldstereo-host
    python3 benches/eval_weld.py [--exe target/release/weldstereo] [--frames 10] [--jobs 2]
"""
import argparse, json, os, subprocess, sys, tempfile, tomllib
from concurrent.futures import ThreadPoolExecutor

PRESETS = [("bead", "bead-on-plate"), ("undercut", "undercut"), ("fillet", "fillet-lap"),
           ("undersize", "undersize-run")]


def seeded(seeds, presets=PRESETS):
    """A session for each preset and seed, named like bead-s7001."""
    return {f"{short}-s{seed}": (preset, {"seed": seed})
            for short, preset in presets for seed in seeds}


# The sessions the defaults were tuned on: the presets' seeds 1, 7 and 11.
TUNE = seeded((1, 7, 11), PRESETS[:3])

# Fresh sessions, name: (preset, overrides as {"section.key": value}).
SESSIONS = {
    **seeded((3001, 3002)),
    "E1": ("bead-on-plate", {"seed": 5001, "bead.width_mm": 6.5, "bead.height_mm": 1.6,
                             "bead.shape": 2.5, "rig.elevation_deg": 60.0,
                             "rig.distance_mm": 160.0}),
    "E2": ("bead-on-plate", {"seed": 5002, "bead.width_mm": 9.5, "bead.height_mm": 2.6,
                             "bead.shape": 3.5, "rig.elevation_deg": 50.0,
                             "rig.baseline_mm": 30.0}),
    "E3": ("undercut", {"seed": 5003, "bead.undercut_mm": 0.3, "rig.elevation_deg": 65.0,
                        "rig.distance_mm": 200.0, "rig.focal_px": 2000.0}),
    "E4": ("undercut", {"seed": 5004, "bead.undercut_mm": 0.6, "bead.undercut_width_mm": 1.0,
                        "bead.height_mm": 2.4, "rig.azimuth_deg": 10.0}),
    "E5": ("fillet-lap", {"seed": 5005, "bead.leg_horizontal_mm": 5.0,
                          "bead.leg_vertical_mm": 4.0, "bead.plate_thickness_mm": 5.0}),
    "E6": ("fillet-lap", {"seed": 5006, "bead.leg_horizontal_mm": 7.0,
                          "bead.leg_vertical_mm": 6.0, "bead.plate_thickness_mm": 7.0,
                          "rig.distance_mm": 190.0, "rig.baseline_mm": 50.0}),
    "W1": ("bead-on-plate", {"seed": 5007, "bead.width_mm": 16.0, "bead.height_mm": 3.0}),
    "W2": ("bead-on-plate", {"seed": 5008, "bead.offset_mm": 6.0, "rig.azimuth_deg": 15.0}),
}

# Held out: run once, after a change was settled on the tuning sessions (and the fresh ones).
HOLDOUT = seeded((7001, 7002))
HOLDOUT.update({
    "H1": ("bead-on-plate", {"seed": 7101, "bead.width_mm": 7.5, "bead.height_mm": 2.0,
                             "bead.shape": 3.0, "rig.distance_mm": 185.0,
                             "rig.elevation_deg": 58.0}),
    "H2": ("undercut", {"seed": 7102, "bead.undercut_mm": 0.45, "bead.undercut_width_mm": 0.7,
                        "rig.baseline_mm": 45.0, "rig.azimuth_deg": -8.0}),
    "H3": ("fillet-lap", {"seed": 7103, "bead.leg_horizontal_mm": 6.0,
                          "bead.leg_vertical_mm": 6.0, "rig.distance_mm": 165.0,
                          "rig.elevation_deg": 52.0}),
    "H4": ("fillet-lap", {"seed": 7104, "bead.leg_horizontal_mm": 4.5,
                          "bead.leg_vertical_mm": 5.5, "bead.plate_thickness_mm": 6.5,
                          "rig.focal_px": 1900.0}),
    "H5": ("bead-on-plate", {"seed": 7105, "bead.width_mm": 5.5, "bead.height_mm": 1.2,
                             "bead.shape": 2.0, "rig.baseline_mm": 35.0, "rig.k1": -0.12}),
    "H6": ("undersize-run", {"seed": 7106, "rig.distance_mm": 210.0, "rig.focal_px": 2100.0}),
})

# A second held-out set, made after the noise-scaled toe level was settled on the tuning and
# fresh sessions (the first held-out set's H6 showed the shelf it fixes): run once.
HOLDOUT2 = seeded((9001, 9002))
HOLDOUT2.update({
    "J1": ("bead-on-plate", {"seed": 9101, "bead.width_mm": 8.5, "bead.height_mm": 1.8,
                             "rig.distance_mm": 175.0, "rig.elevation_deg": 62.0,
                             "rig.k1": -0.08}),
    "J2": ("undercut", {"seed": 9102, "bead.undercut_mm": 0.35, "bead.undercut_width_mm": 0.9,
                        "rig.baseline_mm": 40.0, "rig.azimuth_deg": 6.0}),
    "J3": ("fillet-lap", {"seed": 9103, "bead.leg_horizontal_mm": 5.5,
                          "bead.leg_vertical_mm": 4.5, "bead.plate_thickness_mm": 6.0,
                          "rig.distance_mm": 180.0}),
    "J4": ("fillet-lap", {"seed": 9104, "bead.leg_horizontal_mm": 6.5,
                          "bead.leg_vertical_mm": 5.0, "bead.plate_thickness_mm": 8.0,
                          "rig.elevation_deg": 56.0, "rig.focal_px": 2200.0}),
    "J5": ("bead-on-plate", {"seed": 9105, "bead.width_mm": 10.5, "bead.height_mm": 2.2,
                             "bead.shape": 2.8, "rig.distance_mm": 195.0,
                             "rig.baseline_mm": 42.0}),
    "J6": ("undersize-run", {"seed": 9106, "rig.distance_mm": 155.0, "rig.elevation_deg": 64.0}),
})

# A third held-out set, made to judge a three-bin crest height (2026-12-18; fresh sessions'
# height 97.5 -> 98.8 %, the tuning sessions' unchanged). Run once with and once without it:
# height 94.3 % either way, so it was not kept; see README for the set's other figures.
HOLDOUT3 = seeded((9301, 9302))
HOLDOUT3.update({
    "K1": ("bead-on-plate", {"seed": 9401, "bead.width_mm": 7.0, "bead.height_mm": 1.5,
                             "rig.distance_mm": 170.0, "rig.elevation_deg": 60.0,
                             "rig.k1": -0.10}),
    "K2": ("undercut", {"seed": 9402, "bead.undercut_mm": 0.4, "bead.undercut_width_mm": 0.8,
                        "rig.baseline_mm": 38.0, "rig.azimuth_deg": -5.0}),
    "K3": ("fillet-lap", {"seed": 9403, "bead.leg_horizontal_mm": 5.0,
                          "bead.leg_vertical_mm": 5.0, "bead.plate_thickness_mm": 7.0,
                          "rig.distance_mm": 185.0}),
    "K4": ("fillet-lap", {"seed": 9404, "bead.leg_horizontal_mm": 6.0,
                          "bead.leg_vertical_mm": 4.5, "bead.plate_thickness_mm": 6.0,
                          "rig.elevation_deg": 58.0, "rig.focal_px": 2000.0}),
    "K5": ("bead-on-plate", {"seed": 9405, "bead.width_mm": 9.0, "bead.height_mm": 2.4,
                             "bead.shape": 2.5, "rig.distance_mm": 160.0,
                             "rig.baseline_mm": 44.0}),
    "K6": ("undersize-run", {"seed": 9406, "rig.distance_mm": 190.0, "rig.elevation_deg": 61.0}),
})

# A fourth held-out set (2026-12-18), written before the median over frames (`run --smooth`)
# was built, and run once with it and once without (`--run-arg=--smooth --run-arg=1`).
HOLDOUT4 = seeded((9601, 9602))
HOLDOUT4.update({
    "L1": ("bead-on-plate", {"seed": 9701, "bead.width_mm": 7.8, "bead.height_mm": 1.7,
                             "rig.distance_mm": 178.0, "rig.elevation_deg": 57.0,
                             "rig.k1": -0.06}),
    "L2": ("undercut", {"seed": 9702, "bead.undercut_mm": 0.5, "bead.undercut_width_mm": 0.75,
                        "rig.baseline_mm": 36.0, "rig.azimuth_deg": 4.0}),
    "L3": ("fillet-lap", {"seed": 9703, "bead.leg_horizontal_mm": 5.5,
                          "bead.leg_vertical_mm": 5.5, "bead.plate_thickness_mm": 6.5,
                          "rig.distance_mm": 172.0}),
    "L4": ("fillet-lap", {"seed": 9704, "bead.leg_horizontal_mm": 6.5,
                          "bead.leg_vertical_mm": 5.0, "bead.plate_thickness_mm": 6.0,
                          "rig.elevation_deg": 60.0, "rig.focal_px": 1900.0}),
    "L5": ("fillet-lap", {"seed": 9705, "bead.leg_horizontal_mm": 4.5,
                          "bead.leg_vertical_mm": 4.0, "bead.plate_thickness_mm": 5.0,
                          "rig.azimuth_deg": -8.0, "rig.baseline_mm": 45.0}),
    "L6": ("undersize-run", {"seed": 9706, "rig.distance_mm": 168.0, "rig.elevation_deg": 59.0}),
})

# A fifth held-out set (2026-12-18), written before a try at how a fillet's upper edge is
# measured (a robust refit, not kept) and run once with and without it; see README.
HOLDOUT5 = seeded((9801, 9802))
HOLDOUT5.update({
    "M1": ("bead-on-plate", {"seed": 9901, "bead.width_mm": 8.8, "bead.height_mm": 2.1,
                             "rig.distance_mm": 182.0, "rig.elevation_deg": 54.0,
                             "rig.k1": -0.07}),
    "M2": ("undercut", {"seed": 9902, "bead.undercut_mm": 0.42, "bead.undercut_width_mm": 0.85,
                        "rig.baseline_mm": 42.0, "rig.azimuth_deg": -6.0}),
    "M3": ("fillet-lap", {"seed": 9903, "bead.leg_horizontal_mm": 6.0,
                          "bead.leg_vertical_mm": 5.5, "bead.plate_thickness_mm": 6.0,
                          "rig.distance_mm": 176.0}),
    "M4": ("fillet-lap", {"seed": 9904, "bead.leg_horizontal_mm": 5.0,
                          "bead.leg_vertical_mm": 4.5, "bead.plate_thickness_mm": 7.0,
                          "rig.elevation_deg": 57.0, "rig.focal_px": 1850.0}),
    "M5": ("fillet-lap", {"seed": 9905, "bead.leg_horizontal_mm": 5.5,
                          "bead.leg_vertical_mm": 5.0, "bead.plate_thickness_mm": 5.5,
                          "rig.azimuth_deg": 7.0, "rig.baseline_mm": 38.0}),
    "M6": ("undersize-run", {"seed": 9906, "rig.distance_mm": 172.0, "rig.elevation_deg": 58.0}),
})

# Sessions whose standoff drifts (2026-12-22): the rig rises or sinks at a steady rate, as over
# a plate tilted 5-10 degrees along the weld at 6 mm/s. Written before the window frames' plate
# refit was built, to judge it: run with `--frames 40 --lead-in 2`, long enough for the plate
# to move the band's worth of a height tolerance several times over.
DRIFT = {
    "D1": ("bead-on-plate", {"seed": 9951, "rig.standoff_drift_mm_s": 0.6}),
    "D2": ("undercut", {"seed": 9952, "rig.standoff_drift_mm_s": -0.6}),
    "D3": ("fillet-lap", {"seed": 9953, "rig.standoff_drift_mm_s": 0.5}),
    "D4": ("bead-on-plate", {"seed": 9954, "rig.standoff_drift_mm_s": -1.0,
                             "rig.elevation_deg": 60.0, "bead.width_mm": 7.0}),
    "D5": ("undersize-run", {"seed": 9955, "rig.standoff_drift_mm_s": 0.8}),
    "D6": ("fillet-lap", {"seed": 9956, "rig.standoff_drift_mm_s": -0.8,
                          "rig.azimuth_deg": 6.0, "bead.leg_horizontal_mm": 6.5}),
}

MEASURES = ["width_mm", "height_mm", "toe_left_deg", "toe_right_deg", "undercut_left_mm",
            "undercut_right_mm"]
FILLET = ["throat_mm", "convexity_mm"]


def value(v):
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, list):
        return "[" + ", ".join(value(x) for x in v) + "]"
    return repr(v)


def tables(v):
    return isinstance(v, list) and v and all(isinstance(x, dict) for x in v)


def dump(scene):
    """TOML for a scene of scalars, one level of tables and arrays of tables in them."""
    lines = [f"{k} = {value(v)}" for k, v in scene.items() if not isinstance(v, dict)]
    for k, table in scene.items():
        if not isinstance(table, dict):
            continue
        lines += ["", f"[{k}]"]
        lines += [f"{kk} = {value(vv)}" for kk, vv in table.items() if not tables(vv)]
        for kk, vv in table.items():
            if tables(vv):
                for item in vv:
                    lines += ["", f"[[{k}.{kk}]]"] + [f"{a} = {value(b)}" for a, b in item.items()]
    return "\n".join(lines) + "\n"


def scene_file(exe, preset, overrides, tmp):
    base = os.path.join(tmp, f"preset-{preset}")
    if not os.path.exists(os.path.join(base, "scene.toml")):
        subprocess.run([exe, "synth", "--scene", preset, "--frames", "1", "--out", base],
                       check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    with open(os.path.join(base, "scene.toml"), "rb") as f:
        scene = tomllib.load(f)
    for key, v in overrides.items():
        *path, last = key.split(".")
        table = scene
        for p in path:
            table = table[p]
        if last not in table:
            raise SystemExit(f"eval_weld: scene {preset} has no key {key}")
        table[last] = v
    return dump(scene)


def session(render, exe, name, preset, overrides, frames, tmp, run_args=(), lead_in=0,
            lead_out=0, cache=None):
    d = os.path.join(tmp, name)
    os.makedirs(d, exist_ok=True)
    text = scene_file(render, preset, overrides, tmp)
    total = frames + lead_in + lead_out
    # A cached recording is reused only for the same scene and frame count.
    rec_dir = os.path.join(cache, name) if cache else d
    rec = os.path.join(rec_dir, "rec")
    stamp = os.path.join(rec_dir, "rendered.toml")
    wanted = f"# frames {total}\n{text}"
    if not (cache and os.path.exists(stamp) and open(stamp).read() == wanted):
        os.makedirs(rec_dir, exist_ok=True)
        path = os.path.join(rec_dir, "scene.toml")
        with open(path, "w") as f:
            f.write(text)
        subprocess.run([render, "synth", "--scene", path, "--frames", str(total), "--out", rec],
                       check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        with open(stamp, "w") as f:
            f.write(wanted)
    out = os.path.join(d, "out")
    subprocess.run([exe, "run", "--source", f"frames:{rec}", "--out", out, *run_args], check=True,
                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    report = subprocess.run([exe, "eval-profiles", "--truth", os.path.join(rec, "truth.csv"),
                             "--profiles", os.path.join(out, "profiles.csv"), "--json"],
                            check=True, capture_output=True, text=True).stdout
    errors = {}
    for m, (t_csv, g_csv) in [(m, ("truth.csv", "profiles.csv")) for m in MEASURES] + \
            [(m, ("truth_measures.csv", "measures.csv")) for m in FILLET]:
        truth = read_csv(os.path.join(rec, t_csv))
        got = {r["frame"]: r for r in read_csv(os.path.join(out, g_csv))}
        errs = []
        for t in truth:
            if not t.get(m) or not lead_in <= int(t["frame"]) < lead_in + frames:
                continue
            g = got.get(t["frame"], {}).get(m)
            errs.append(float(g) - float(t[m]) if g else None)
        errors[m] = errs
    return name, {r["metric"]: r for r in json.loads(report)}, errors


def read_csv(path):
    with open(path) as f:
        head = f.readline().strip().split(",")
        return [dict(zip(head, line.rstrip("\n").split(","))) for line in f]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--exe", default="target/release/weldstereo")
    ap.add_argument("--frames", type=int, default=10)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--set", default="fresh",
                    choices=["fresh", "tune", "holdout", "holdout2", "holdout3", "holdout4",
                             "holdout5", "drift"],
                    help="fresh sessions (the default), the tuning sessions or a held-out set")
    ap.add_argument("--only", nargs="*", help="session names to run")
    ap.add_argument("--lead-in", type=int, default=0,
                    help="frames rendered before the scored ones: the sensor locks on to the "
                         "plate on its first frame and measures from the next")
    ap.add_argument("--lead-out", type=int, default=0,
                    help="frames rendered after the scored ones, not scored: the frames a weld "
                         "that goes on gives a median centred on each frame")
    ap.add_argument("--render-exe", help="the weldstereo that renders the sessions (default: "
                    "--exe), so a build without a newer scene key can be measured on them")
    ap.add_argument("--cache", help="keep the rendered sessions in this folder and reuse them "
                    "(the same scene and frame count) on the next run")
    ap.add_argument("--run-arg", action="append", default=[],
                    help="an argument for `run` (repeat for more), e.g. --run-arg=--whole")
    a = ap.parse_args()
    if a.set != "fresh":
        chosen = {"tune": TUNE, "holdout": HOLDOUT, "holdout2": HOLDOUT2,
                  "holdout3": HOLDOUT3, "holdout4": HOLDOUT4,
                  "holdout5": HOLDOUT5, "drift": DRIFT}[a.set]
        SESSIONS.clear()
        SESSIONS.update(chosen)
    names = a.only or list(SESSIONS)
    tol = {}
    with tempfile.TemporaryDirectory() as tmp:
        # Presets first, so parallel sessions do not render the same one twice.
        render = a.render_exe or a.exe
        for preset in {SESSIONS[n][0] for n in names}:
            scene_file(render, preset, {}, tmp)
        with ThreadPoolExecutor(a.jobs) as pool:
            results = list(pool.map(
                lambda n: session(render, a.exe, n, *SESSIONS[n], a.frames, tmp, a.run_arg,
                                  a.lead_in, a.lead_out, a.cache),
                names))
    print(f"{len(names)} sessions of {a.frames} frames after {a.lead_in} lead-in and before "
          f"{a.lead_out} lead-out; within = share of frames within tolerance (unmeasured frames "
          "count as outside)")
    print(f"{'session':<17}" + "".join(f"{m[:-3]:>14}" for m in MEASURES + FILLET))
    totals = {m: [] for m in MEASURES + FILLET}
    for name, report, errors in results:
        cells = []
        for m in MEASURES + FILLET:
            r = report.get(m)
            if r and r["frames"] and errors[m]:
                tol[m] = r["tolerance"]
                inside = sum(1 for e in errors[m] if e is not None and abs(e) <= tol[m])
                cells.append(f"{100 * inside / len(errors[m]):13.0f}%")
                totals[m] += errors[m]
            else:
                cells.append(f"{'-':>14}")
        print(f"{name:<17}" + "".join(cells))
    print()
    print(f"{'measure':<19}{'frames':>7}{'within':>8}{'bias':>9}{'sd':>8}{'p95':>8}{'max':>8}")
    for m, errs in totals.items():
        if not errs:
            continue
        got = [e for e in errs if e is not None]
        inside = sum(1 for e in got if abs(e) <= tol[m])
        n = len(got)
        bias = sum(got) / n if n else float("nan")
        sd = (sum((e - bias) ** 2 for e in got) / n) ** 0.5 if n else float("nan")
        absd = sorted(abs(e) for e in got)
        p95 = absd[round((n - 1) * 0.95)] if n else float("nan")
        mx = absd[-1] if n else float("nan")
        print(f"{m:<19}{len(errs):7d}{100 * inside / len(errs):7.1f}%{bias:+9.3f}{sd:8.3f}"
              f"{p95:8.3f}{mx:8.3f}")


if __name__ == "__main__":
    sys.exit(main())
