//! Every construction error is typed and returned before any row is processed; rows of the wrong
//! length are refused; memory depends on width and disparities only.

use weldstereo_core::aggregate::Aggregation;
use weldstereo_core::census::{AbsDiff, CensusConfig};
use weldstereo_core::{ConfigError, RowError, StereoConfig, StereoMatcher};

fn build(cfg: StereoConfig) -> Result<(), ConfigError> {
    cfg.validate()?;
    let mut storage = vec![0u64; cfg.working_memory_words()?];
    StereoMatcher::new(cfg, &mut storage).map(|_| ())
}

#[test]
fn each_bad_configuration_has_its_own_error() {
    let ok = StereoConfig::new(100, 16);
    assert_eq!(build(ok), Ok(()));
    let cases: Vec<(StereoConfig, ConfigError)> = vec![
        (StereoConfig { width: 0, ..ok }, ConfigError::ZeroWidth),
        (
            StereoConfig { width: 20000, ..ok },
            ConfigError::WidthTooLarge { width: 20000 },
        ),
        (
            StereoConfig {
                num_disparities: 0,
                ..ok
            },
            ConfigError::ZeroDisparities,
        ),
        (
            StereoConfig {
                num_disparities: 101,
                ..ok
            },
            ConfigError::TooManyDisparities {
                num: 101,
                width: 100,
            },
        ),
        (
            StereoConfig {
                width: 9000,
                min_disparity: 4000,
                num_disparities: 96,
                ..ok
            },
            ConfigError::DisparityRange { min: 4000, num: 96 },
        ),
        (
            StereoConfig {
                census: CensusConfig::new(8, 7, true),
                ..ok
            },
            ConfigError::EvenWindow {
                width: 8,
                height: 7,
            },
        ),
        (
            StereoConfig {
                census: CensusConfig::new(9, 9, false),
                ..ok
            },
            ConfigError::CensusTooLarge { bits: 80 },
        ),
        (
            StereoConfig {
                width: 7,
                num_disparities: 4,
                census: CensusConfig::new(9, 7, true),
                ..ok
            },
            ConfigError::WindowWiderThanImage {
                window: 9,
                width: 7,
            },
        ),
        (
            StereoConfig {
                aggregation: Aggregation::Local {
                    width: 4,
                    height: 5,
                },
                ..ok
            },
            ConfigError::EvenWindow {
                width: 4,
                height: 5,
            },
        ),
        (
            StereoConfig {
                aggregation: Aggregation::Local {
                    width: 101,
                    height: 1,
                },
                ..ok
            },
            ConfigError::WindowWiderThanImage {
                window: 101,
                width: 100,
            },
        ),
        (
            StereoConfig {
                census: CensusConfig::new(9, 7, false),
                aggregation: Aggregation::Local {
                    width: 33,
                    height: 33,
                },
                ..ok
            },
            ConfigError::BoxTooLarge {
                max_sum: 33 * 33 * (62 + 8),
            },
        ),
        (
            StereoConfig {
                aggregation: Aggregation::Sgm {
                    p1: 0,
                    p2: 10,
                    gamma: 0,
                    from_right: true,
                },
                ..ok
            },
            ConfigError::PenaltyOrder { p1: 0, p2: 10 },
        ),
        (
            StereoConfig {
                aggregation: Aggregation::Sgm {
                    p1: 10,
                    p2: 10,
                    gamma: 0,
                    from_right: true,
                },
                ..ok
            },
            ConfigError::PenaltyOrder { p1: 10, p2: 10 },
        ),
        (
            StereoConfig {
                aggregation: Aggregation::Sgm {
                    p1: 10,
                    p2: 20000,
                    gamma: 0,
                    from_right: true,
                },
                ..ok
            },
            ConfigError::PenaltyTooLarge {
                p2: 20000,
                max: 13107 - (24 + 8),
            },
        ),
        (
            StereoConfig {
                uniqueness_percent: 100,
                ..ok
            },
            ConfigError::Uniqueness { percent: 100 },
        ),
        (
            StereoConfig {
                intensity: AbsDiff { shift: 8, cap: 8 },
                ..ok
            },
            ConfigError::AbsDiffShift { shift: 8 },
        ),
        (
            StereoConfig {
                intensity: AbsDiff { shift: 0, cap: 240 },
                ..ok
            },
            ConfigError::CostTooLarge { max: 24 + 240 },
        ),
    ];
    for (cfg, want) in cases {
        assert_eq!(build(cfg), Err(want), "{cfg:?}");
        assert_eq!(
            cfg.working_memory_words(),
            Err(want),
            "sizing refuses it too"
        );
        assert!(!want.to_string().is_empty());
    }
}

#[test]
fn storage_must_cover_the_reported_size_exactly() {
    let cfg = StereoConfig::new(123, 40);
    let words = cfg.working_memory_words().unwrap();
    let mut storage = vec![0u64; words];
    assert!(StereoMatcher::new(cfg, &mut storage[..words]).is_ok());
    let err = StereoMatcher::new(cfg, &mut storage[..words - 1]).err();
    assert_eq!(
        err,
        Some(ConfigError::StorageTooSmall {
            needed: words,
            given: words - 1
        })
    );
}

#[test]
fn rows_of_the_wrong_length_are_refused_and_not_consumed() {
    let cfg = StereoConfig::new(50, 8);
    let mut storage = vec![0u64; cfg.working_memory_words().unwrap()];
    let mut m = StereoMatcher::new(cfg, &mut storage).unwrap();
    let (row, short) = ([7u8; 50], [7u8; 49]);
    let mut out = [0u16; 50];
    let mut short_out = [0u16; 10];
    assert_eq!(
        m.push_row(&short, &row, &mut out),
        Err(RowError::Length {
            which: "left",
            expected: 50,
            got: 49
        })
    );
    assert_eq!(
        m.push_row(&row, &short, &mut out),
        Err(RowError::Length {
            which: "right",
            expected: 50,
            got: 49
        })
    );
    assert_eq!(
        m.push_row(&row, &row, &mut short_out),
        Err(RowError::Length {
            which: "out",
            expected: 50,
            got: 10
        })
    );
    // Nothing was consumed: a 3-row frame still yields exactly 3 rows.
    let mut n = 0;
    for _ in 0..3 {
        n += m.push_row(&row, &row, &mut out).unwrap().is_some() as usize;
    }
    while m.finish(&mut out).is_some() {
        n += 1;
    }
    assert_eq!(n, 3);
}

#[test]
fn memory_depends_on_width_and_disparities_never_height() {
    // The bound: 741 x 500 x 80 sgm in at most 1 MiB. The configuration has no height.
    let cfg = StereoConfig::new(741, 80);
    let bytes = cfg.working_memory_bytes().unwrap();
    assert!(bytes <= 1 << 20, "{bytes} bytes");
    // Any height runs in that same storage.
    let mut storage = vec![0u64; cfg.working_memory_words().unwrap()];
    let mut m = StereoMatcher::new(cfg, &mut storage).unwrap();
    let row: Vec<u8> = (0..741u32)
        .map(|x| (x.wrapping_mul(2654435761) >> 24) as u8)
        .collect();
    let mut out = vec![0u16; 741];
    for height in [1usize, 5, 2000] {
        let mut n = 0;
        for _ in 0..height {
            n += m.push_row(&row, &row, &mut out).unwrap().is_some() as usize;
        }
        while m.finish(&mut out).is_some() {
            n += 1;
        }
        assert_eq!(n, height);
    }
}

#[test]
fn any_pixel_content_is_safe() {
    // Extreme and adversarial content through every mode: no panic, every row out.
    let w = 64;
    let patterns: Vec<Vec<u8>> = vec![
        vec![0; w],
        vec![255; w],
        (0..w).map(|x| if x % 2 == 0 { 0 } else { 255 }).collect(),
    ];
    for agg in [
        Aggregation::Sgm {
            p1: 1,
            p2: 2,
            gamma: 255,
            from_right: true,
        },
        Aggregation::Sgm {
            p1: 1,
            p2: 16383 - (62 + 8),
            gamma: 1,
            from_right: false,
        },
        Aggregation::Sgm {
            p1: 1,
            p2: 13107 - (62 + 8),
            gamma: 1,
            from_right: true,
        },
        Aggregation::Local {
            width: 1,
            height: 1,
        },
    ] {
        for num in [1u16, 64] {
            let cfg = StereoConfig {
                aggregation: agg,
                census: CensusConfig::new(9, 7, false),
                ..StereoConfig::new(w, num)
            };
            let mut storage = vec![0u64; cfg.working_memory_words().unwrap()];
            let mut m = StereoMatcher::new(cfg, &mut storage).unwrap();
            let mut out = vec![0u16; w];
            let mut n = 0;
            for y in 0..30 {
                let (l, r) = (&patterns[y % 3], &patterns[(y + 1) % 3]);
                n += m.push_row(l, r, &mut out).unwrap().is_some() as usize;
            }
            while m.finish(&mut out).is_some() {
                n += 1;
            }
            assert_eq!(n, 30);
        }
    }
}
