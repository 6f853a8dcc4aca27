//! The quality rules: ISO 5817 and AWS D1.1 limits, tolerance bands, unmeasured profiles.

use weldstereo_core::quality::{
    Band, Joint, LengthRule, Level, Measured, Rule, Spec, SpecError, Verdict,
};

fn bead(width: f32, height: f32, toe: f32, cut: f32) -> Measured {
    Measured {
        width: Some(width),
        height: Some(height),
        toe_angles: (Some(toe), Some(toe)),
        undercut: (Some(cut), Some(cut)),
        ..Measured::default()
    }
}

fn rules(spec: &Spec, m: &Measured) -> Vec<(&'static str, f32)> {
    spec.judge(m)
        .findings
        .iter()
        .map(|f| (f.rule.name(), f.by))
        .collect()
}

#[test]
fn iso5817_butt_limits_per_level() {
    // t = 8 mm, b = 10 mm: undercut 0.4 / 0.5 (capped) / 1.0 (capped); excess metal
    // 1 + 0.1b = 2 / 1 + 0.15b = 2.5 / 1 + 0.25b = 3.5; toe 150 / 110 / 90.
    let cases = [
        (Level::B, 0.4, 2.0, 150.0),
        (Level::C, 0.5, 2.5, 110.0),
        (Level::D, 1.0, 3.5, 90.0),
    ];
    for (level, cut, metal, toe) in cases {
        let spec = Spec::iso5817(level, Joint::Butt, 8.0).unwrap();
        let at_limits = bead(10.0, metal, toe, cut);
        assert_eq!(spec.judge(&at_limits).verdict, Verdict::Pass, "{level:?}");
        let over = bead(10.0, metal + 0.3, toe - 5.0, cut + 0.1);
        let found = rules(&spec, &over);
        let names: Vec<_> = found.iter().map(|f| f.0).collect();
        assert_eq!(
            names,
            [
                "5011-undercut",
                "5011-undercut",
                "505-toe-angle",
                "505-toe-angle",
                "502-excess-weld-metal"
            ],
            "{level:?}"
        );
        for (name, by) in found {
            let want = match name {
                "5011-undercut" => 0.1,
                "505-toe-angle" => 5.0,
                _ => 0.3,
            };
            assert!((by - want).abs() < 1e-4, "{level:?} {name}: {by}");
        }
    }
    // Excess weld metal caps at 5 / 7 / 10 mm for wide beads.
    let wide = |l| {
        Spec::iso5817(l, Joint::Butt, 8.0)
            .unwrap()
            .excess_metal
            .unwrap()
            .at(200.0)
    };
    assert_eq!(
        [wide(Level::B), wide(Level::C), wide(Level::D)],
        [5.0, 7.0, 10.0]
    );
}

#[test]
fn iso5817_fillet_limits() {
    let spec = Spec::iso5817(Level::C, Joint::Fillet, 10.0).unwrap();
    // Convexity 1 + 0.15 b, b = 8.5 mm face: 2.275 mm; toe 100 degrees; one toe on the plate.
    let mut m = Measured {
        legs: Some((6.0, 6.0)),
        throat: Some(4.2),
        convexity: Some(2.2),
        face_width: Some(8.5),
        toe_angles: (None, Some(120.0)),
        undercut: (None, Some(0.3)),
        ..Measured::default()
    };
    assert_eq!(spec.judge(&m).verdict, Verdict::Pass);
    m.convexity = Some(2.5);
    m.toe_angles.1 = Some(95.0);
    let found = rules(&spec, &m);
    assert_eq!(found.len(), 2, "{found:?}");
    assert_eq!(found[0].0, "505-toe-angle");
    assert!((found[0].1 - 5.0).abs() < 1e-4);
    assert_eq!(found[1].0, "503-convexity");
    assert!((found[1].1 - 0.225).abs() < 1e-4);
    // Convexity caps at 3 / 4 / 5 mm.
    let cap = |l| {
        Spec::iso5817(l, Joint::Fillet, 10.0)
            .unwrap()
            .convexity
            .unwrap()
            .cap
    };
    assert_eq!(
        [cap(Level::B), cap(Level::C), cap(Level::D)],
        [3.0, 4.0, 5.0]
    );
}

#[test]
fn missing_measures_are_unmeasured_never_passing() {
    let spec = Spec::iso5817(Level::B, Joint::Butt, 10.0).unwrap();
    let mut m = bead(8.0, 1.5, 160.0, 0.1);
    assert_eq!(spec.judge(&m).verdict, Verdict::Pass);
    m.toe_angles.0 = Some(f32::NAN);
    assert_eq!(spec.judge(&m).verdict, Verdict::Unmeasured);
    m.undercut.1 = Some(0.9);
    assert_eq!(
        spec.judge(&m).verdict,
        Verdict::Fail,
        "a violation outranks a gap"
    );
    assert_eq!(
        spec.judge(&Measured::default()).verdict,
        Verdict::Unmeasured
    );
    // Without a width the excess-weld-metal limit is unknown.
    let mut no_width = bead(8.0, 1.5, 160.0, 0.1);
    no_width.width = None;
    assert_eq!(spec.judge(&no_width).verdict, Verdict::Unmeasured);
}

#[test]
fn tolerance_bands_flag_both_sides() {
    let mut spec = Spec::none(Joint::Butt);
    spec.width = Some(Band { min: 7.0, max: 9.0 });
    spec.height = Some(Band { min: 1.0, max: 2.5 });
    let narrow = spec.judge(&bead(6.5, 3.0, 150.0, 0.0));
    let names: Vec<_> = narrow.findings.iter().map(|f| (f.rule, f.by)).collect();
    assert_eq!(names, [(Rule::Width, 0.5), (Rule::Height, 0.5)]);
    assert_eq!(narrow.findings[0].to_string(), "width+0.50mm");
    let mut fillet = Spec::none(Joint::Fillet);
    fillet.legs = Some(Band { min: 5.0, max: 7.0 });
    let m = Measured {
        legs: Some((4.5, 7.25)),
        ..Measured::default()
    };
    let j = fillet.judge(&m);
    let by: Vec<_> = j.findings.iter().map(|f| (f.rule.name(), f.by)).collect();
    assert_eq!(by, [("leg", 0.5), ("leg", 0.25)]);
}

#[test]
fn aws_undercut_and_bad_thickness() {
    let spec = Spec::aws_d1_1(Joint::Butt, 10.0).unwrap();
    let j = spec.judge(&bead(8.0, 2.0, 120.0, 1.2));
    assert_eq!(j.verdict, Verdict::Fail);
    assert_eq!(j.findings.len(), 2);
    assert_eq!(
        Spec::aws_d1_1(Joint::Butt, 30.0)
            .unwrap()
            .judge(&bead(8.0, 2.0, 120.0, 1.2))
            .verdict,
        Verdict::Pass
    );
    for t in [0.0, -1.0, f32::NAN] {
        assert!(matches!(
            Spec::iso5817(Level::C, Joint::Butt, t),
            Err(SpecError::Thickness(_))
        ));
    }
    let e = Spec::iso5817(Level::C, Joint::Butt, 3.0).unwrap_err();
    assert_eq!(
        e.to_string(),
        "plate thickness 3 mm: the ISO 5817 limits built in are those for t > 3 mm"
    );
}

/// Push profiles every 0.5 mm from 0 to `end` mm, over the limit inside `spans`; the largest
/// accumulated length seen.
fn worst_length<const N: usize>(rule: &mut LengthRule<N>, spans: &[(f32, f32)], end: f32) -> f32 {
    let mut worst: f32 = 0.0;
    let mut at = 0.0;
    while at <= end {
        let over = spans.iter().any(|&(a, b)| at > a && at <= b);
        worst = worst.max(rule.push(at, over));
        at += 0.5;
    }
    worst
}

#[test]
fn length_rule_counts_over_limit_weld_in_a_sliding_window() {
    // AWS D1.1: 50 mm in any 300 mm. Two 30 mm stretches 200 mm apart fall in one window...
    let mut rule = LengthRule::<16>::new(300.0, 50.0);
    let near = worst_length(&mut rule, &[(0.0, 30.0), (230.0, 260.0)], 600.0);
    assert_eq!(near, 60.0);
    assert!(rule.exceeded(near));
    // ...280 mm apart they never do.
    let mut rule = LengthRule::<16>::new(300.0, 50.0);
    let far = worst_length(&mut rule, &[(0.0, 30.0), (310.0, 340.0)], 600.0);
    assert_eq!(far, 30.0);
    assert!(!rule.exceeded(far));
    // Positions that are not numbers are skipped.
    assert_eq!(rule.push(f32::NAN, true), rule.push(600.0, false));
}

#[test]
fn length_rule_out_of_room_errs_towards_failing() {
    // Room for two spans, three come: the two nearest merge and their gap counts as over.
    let spans = [(0.0, 10.0), (20.0, 30.0), (100.0, 110.0)];
    let mut small = LengthRule::<2>::new(300.0, 50.0);
    let mut room = LengthRule::<8>::new(300.0, 50.0);
    let (merged, exact) = (
        worst_length(&mut small, &spans, 120.0),
        worst_length(&mut room, &spans, 120.0),
    );
    assert_eq!(exact, 30.0);
    assert_eq!(merged, 40.0);
}
