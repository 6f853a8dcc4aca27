//! The measures' median over frames against a plain reference: the window's values sorted;
//! trailing ([`Smoother`]) and centred ([`Centred`], the sensor's).

mod common;
use common::Lcg;
use weldstereo_core::profile::smooth::{Centred, Shape, Smoother, SMOOTH_MAX, VALUES};

/// The reference: over the frames of the current run of one shape, the last `window` entries
/// (a skipped frame is an entry of no values); per value, the median of those present, NaN
/// when this frame has none.
fn reference(history: &[Option<[f32; VALUES]>], window: usize) -> [f32; VALUES] {
    let now = history
        .last()
        .copied()
        .flatten()
        .unwrap_or([f32::NAN; VALUES]);
    let recent = &history[history.len().saturating_sub(window)..];
    let mut out = [f32::NAN; VALUES];
    for k in 0..VALUES {
        if !now[k].is_finite() {
            continue;
        }
        let v: Vec<f32> = recent
            .iter()
            .flatten()
            .map(|f| f[k])
            .filter(|x| x.is_finite())
            .collect();
        out[k] = median(v);
    }
    out
}

/// The median of `v` (sorted here), the mean of the middle two for an even count.
fn median(mut v: Vec<f32>) -> f32 {
    v.sort_by(f32::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        (v[n / 2 - 1] + v[n / 2]) / 2.0
    }
}

/// Each value equal to the reference's, NaN where it is NaN.
fn assert_same(got: &[f32; VALUES], want: &[f32; VALUES], at: std::fmt::Arguments<'_>) {
    for k in 0..VALUES {
        assert!(
            got[k] == want[k] || (got[k].is_nan() && want[k].is_nan()),
            "{at}, value {k}: {} against {}",
            got[k],
            want[k]
        );
    }
}

#[test]
fn smoother_matches_the_sorted_window() {
    let mut rng = Lcg(17);
    for window in 1..=SMOOTH_MAX {
        let mut s = Smoother::new(window).unwrap();
        // The frames since a push's shape last changed.
        let mut history: Vec<Option<[f32; VALUES]>> = Vec::new();
        let mut shape = Shape::Bead;
        let mut pushed = None;
        for frame in 0..300 {
            let r = rng.next();
            if r.is_multiple_of(23) {
                shape = match shape {
                    Shape::Bead => Shape::Fillet {
                        upper_on_right: r.is_multiple_of(2),
                    },
                    _ => Shape::Bead,
                };
            }
            if r.is_multiple_of(7) {
                s.skip();
                if !history.is_empty() {
                    history.push(None);
                }
                continue;
            }
            let mut v = [0.0f32; VALUES];
            for x in v.iter_mut() {
                let u = rng.next();
                // Quarter-millimetre steps, some missing: ties and gaps both occur.
                *x = if u.is_multiple_of(11) {
                    f32::NAN
                } else {
                    (u % 40) as f32 * 0.25
                };
            }
            // A push of another shape than the last push starts a new series.
            if pushed != Some(shape) {
                history.clear();
                pushed = Some(shape);
            }
            history.push(Some(v));
            let got = s.push(shape, v);
            let want = reference(&history, window);
            assert_same(&got, &want, format_args!("window {window}, frame {frame}"));
        }
    }
}

#[test]
fn a_step_is_followed_within_half_the_window() {
    let mut s = Smoother::new(5).unwrap();
    let widths: Vec<f32> = (0..10)
        .map(|f| {
            let w = if f < 5 { 8.0 } else { 6.0 };
            s.push(Shape::Bead, [w; VALUES])[0]
        })
        .collect();
    // The median holds the old width for two frames after the step, then takes the new one.
    assert_eq!(
        widths,
        [8.0, 8.0, 8.0, 8.0, 8.0, 8.0, 8.0, 6.0, 6.0, 6.0],
        "{widths:?}"
    );
}

/// The centred reference: frame `e` of `frames` (each with its run and values, `None` for a
/// gap) over frames `e - (window - 1 - window / 2) ..= e + window / 2` of those there are, of
/// its run.
fn centred_reference(
    frames: &[(u32, Option<[f32; VALUES]>)],
    e: usize,
    window: usize,
) -> [f32; VALUES] {
    let (run, own) = frames[e];
    let own = own.unwrap_or([f32::NAN; VALUES]);
    let lag = window / 2;
    let lo = e.saturating_sub(window - 1 - lag);
    let hi = (e + lag).min(frames.len() - 1);
    let mut out = [f32::NAN; VALUES];
    for k in 0..VALUES {
        if !own[k].is_finite() {
            continue;
        }
        let v: Vec<f32> = frames[lo..=hi]
            .iter()
            .filter(|f| f.0 == run)
            .filter_map(|f| f.1.map(|x| x[k]))
            .filter(|x| x.is_finite())
            .collect();
        out[k] = median(v);
    }
    out
}

#[test]
fn centred_matches_the_sorted_window_around_each_frame() {
    let mut rng = Lcg(29);
    for window in 1..=SMOOTH_MAX {
        let mut s = Centred::new(window).unwrap();
        assert_eq!(s.lag(), window / 2);
        let mut frames: Vec<(u32, Option<[f32; VALUES]>)> = Vec::new();
        let (mut run, mut shape, mut pushed) = (0u32, Shape::Bead, None);
        for frame in 0..300 {
            let r = rng.next();
            if r.is_multiple_of(23) {
                shape = match shape {
                    Shape::Bead => Shape::Fillet {
                        upper_on_right: r.is_multiple_of(2),
                    },
                    _ => Shape::Bead,
                };
            }
            if r.is_multiple_of(53) {
                s.clear();
                run += 1;
                pushed = None;
            }
            if r.is_multiple_of(7) {
                s.skip();
                frames.push((run, None));
            } else {
                let mut v = [0.0f32; VALUES];
                for x in v.iter_mut() {
                    let u = rng.next();
                    *x = if u.is_multiple_of(11) {
                        f32::NAN
                    } else {
                        (u % 40) as f32 * 0.25
                    };
                }
                if pushed != Some(shape) {
                    run += 1;
                    pushed = Some(shape);
                }
                s.push(shape, v);
                frames.push((run, Some(v)));
            }
            let newest = frames.len() - 1;
            for back in 0..=s.lag() + 1 {
                let got = s.median(back);
                if back > s.lag() || back > newest {
                    assert!(got.is_none(), "window {window}, frame {frame}, back {back}");
                    continue;
                }
                let got = got.unwrap();
                let want = centred_reference(&frames, newest - back, window);
                assert_same(
                    &got,
                    &want,
                    format_args!("window {window}, frame {frame}, back {back}"),
                );
            }
        }
    }
}

#[test]
fn a_centred_step_is_reported_where_it_is() {
    let mut s = Centred::new(5).unwrap();
    let mut widths = Vec::new();
    for f in 0..10 {
        let w = if f < 5 { 8.0 } else { 6.0 };
        s.push(Shape::Bead, [w; VALUES]);
        // Frame f - 2's median, now known.
        if let Some(m) = s.median(2) {
            widths.push(m[0]);
        }
    }
    // Then the last two, their windows cut short at the end.
    widths.extend([1, 0].map(|b| s.median(b).unwrap()[0]));
    assert_eq!(
        widths,
        [8.0, 8.0, 8.0, 8.0, 8.0, 6.0, 6.0, 6.0, 6.0, 6.0],
        "{widths:?}"
    );
}
