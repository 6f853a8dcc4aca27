//! The sensor image: what the host exports is what the core parses, field by field and table
//! by table; every kind of corruption or mismatch gives its own typed error; no input panics.

use std::collections::BTreeMap;
use std::sync::OnceLock;
use weldstereo_core::aggregate::Aggregation;
use weldstereo_core::quality::{Joint, Level, SpecError, SpecSource, Standard, Tolerance};
use weldstereo_core::rectify::TableShape;
use weldstereo_core::sensor::image::{
    self, kind, tag, Geometry, ImageError, ImageWriter, MatcherSettings, SensorImage,
    SensorImageParts, SpecSettings, WeldSettings, HEADER_LEN, MUST_UNDERSTAND,
};
use weldstereo_core::ConfigError;
use weldstereo_host::calib::{Calibration, DEFAULT_GRID_LOG2};
use weldstereo_host::sensor_image;
use weldstereo_host::synth::{scene::Scene, Rig};
use weldstereo_host::weld::{band_config, q_rows, rectified_camera, ProfileSettings};

/// A spec with every field a standard allows set.
fn iso_spec() -> SpecSettings {
    let t = |nominal, minus, plus| {
        Some(Tolerance {
            nominal,
            minus,
            plus,
        })
    };
    SpecSettings {
        source: SpecSource {
            standard: Some(Standard::Iso5817 {
                level: Level::C,
                thickness: 10.0,
            }),
            width_mm: t(8.0, 1.0, 1.5),
            height_mm: t(2.0, 0.5, 0.75),
            leg_mm: t(6.0, 0.5, 1.0),
            throat_mm: t(4.2, 0.3, 0.6),
            throat_nominal_mm: Some(4.0),
            leg_nominal_mm: None,
            undercut_max_mm: Some(0.4),
            toe_angle_min_deg: Some(100.0),
        },
        placed: true,
    }
}

/// The mock rig's calibration and its exported image (fitted once for the whole file).
fn mock() -> &'static (Calibration, Vec<u8>) {
    static MOCK: OnceLock<(Calibration, Vec<u8>)> = OnceLock::new();
    MOCK.get_or_init(|| {
        let dir = std::env::temp_dir().join(format!("weldstereo-image-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let scene = Scene::load("bead-on-plate").unwrap();
        let cal = Rig::new(&scene, &dir).unwrap().calib;
        std::fs::remove_dir_all(&dir).unwrap();
        let settings = ProfileSettings {
            travel_mm_s: Some(6.0),
            spec: Some(iso_spec().source),
            ..ProfileSettings::default()
        };
        let bytes = sensor_image::build(&cal, DEFAULT_GRID_LOG2, &settings).unwrap();
        (cal, bytes)
    })
}

/// A small image of an ideal 64x48 rig, with ramps in its tables and a spec.
fn small_parts(tables: &mut (Vec<i16>, Vec<i16>)) -> SensorImageParts<'_> {
    let shape = TableShape {
        width: 64,
        height: 48,
        step_log2: 4,
    };
    tables.0 = (0..shape.entries() as i16).collect();
    tables.1 = (0..shape.entries() as i16).map(|v| -v).collect();
    SensorImageParts {
        spec: Some(iso_spec()),
        weld: WeldSettings {
            travel_mm_s: Some(6.0),
            ..WeldSettings::default()
        },
        ..SensorImageParts::new(Geometry::parallel(shape, 300.0, 40.0), &tables.0, &tables.1)
    }
}

fn encode(parts: &SensorImageParts<'_>) -> Vec<u8> {
    let mut bytes = vec![0; image::encoded_len(parts).unwrap()];
    assert_eq!(image::write(parts, &mut bytes), Ok(bytes.len()));
    bytes
}

fn small() -> Vec<u8> {
    let mut tables = Default::default();
    let bytes = encode(&small_parts(&mut tables));
    SensorImage::parse(&bytes).unwrap();
    bytes
}

fn parse(bytes: &[u8]) -> Result<SensorImage<'_>, ImageError> {
    SensorImage::parse(bytes)
}

/// The sections of a valid image, as `(tag, payload)`.
fn sections(bytes: &[u8]) -> Vec<(u16, Vec<u8>)> {
    parse(bytes)
        .unwrap()
        .sections()
        .map(|s| (s.tag, s.payload.to_vec()))
        .collect()
}

/// An image of these sections, in this order.
fn assemble(sections: &[(u16, Vec<u8>)]) -> Vec<u8> {
    let mut count = ImageWriter::counting();
    for (t, p) in sections {
        count.section(*t, p).unwrap();
    }
    let mut bytes = vec![0; count.finish().unwrap()];
    let mut w = ImageWriter::new(&mut bytes).unwrap();
    for (t, p) in sections {
        w.section(*t, p).unwrap();
    }
    w.finish().unwrap();
    bytes
}

/// `bytes` with section `t`'s payload replaced by `edit`'s.
fn edit_section(bytes: &[u8], t: u16, edit: impl Fn(&mut Vec<u8>)) -> Vec<u8> {
    let mut s = sections(bytes);
    let payload = &mut s.iter_mut().find(|(x, _)| *x == t).unwrap().1;
    edit(payload);
    assemble(&s)
}

/// A record: key, kind, value, padding.
fn record(key: u16, kind: u8, value: &[u8]) -> Vec<u8> {
    let mut r = key.to_le_bytes().to_vec();
    r.extend([kind, value.len() as u8]);
    r.extend(value);
    while !r.len().is_multiple_of(4) {
        r.push(0);
    }
    r
}

/// The records of a settings payload: `(offset, key)`.
fn record_offsets(payload: &[u8]) -> Vec<(usize, u16)> {
    let mut out = Vec::new();
    let mut at = 0;
    while at < payload.len() {
        let key = u16::from_le_bytes([payload[at], payload[at + 1]]);
        out.push((at, key));
        at += (4 + payload[at + 3] as usize).div_ceil(4) * 4;
    }
    out
}

/// Remove record `key` from a settings payload.
fn drop_record(payload: &mut Vec<u8>, key: u16) {
    let offsets = record_offsets(payload);
    let i = offsets.iter().position(|(_, k)| *k == key).unwrap();
    let start = offsets[i].0;
    let end = offsets.get(i + 1).map_or(payload.len(), |(o, _)| *o);
    payload.drain(start..end);
}

/// Replace record `key`'s kind and value.
fn set_record(payload: &mut Vec<u8>, key: u16, kind: u8, value: &[u8]) {
    drop_record(payload, key);
    payload.extend(record(key, kind, value));
}

#[test]
fn round_trip_of_the_mock_gives_every_field_and_the_hosts_tables() {
    let (cal, bytes) = mock();
    let img = parse(bytes).unwrap();
    assert_eq!(img.version(), (1, 1));
    assert_eq!(img.bytes().len(), bytes.len());
    assert_eq!(img.checksum().to_le_bytes(), bytes[12..16]);
    let g = img.geometry();
    let (shape, left) = cal.remap_table(0, DEFAULT_GRID_LOG2).unwrap();
    let (_, right) = cal.remap_table(1, DEFAULT_GRID_LOG2).unwrap();
    assert_eq!((g.raw_width, g.raw_height), (cal.width, cal.height));
    assert_eq!(g.shape, shape);
    assert_eq!(
        (g.shape.width, g.shape.height, g.shape.step_log2),
        (640, 480, 4)
    );
    assert_eq!(g.q, q_rows(cal));
    assert_eq!(g.focal_px, cal.rect.focal());
    assert_eq!(g.baseline_mm, cal.rect.baseline());
    assert_eq!(g.camera, rectified_camera(cal));

    let mut out = vec![0i16; shape.entries() + 3];
    let copied = img.left_table_into(&mut out).unwrap();
    assert_eq!(copied.shape(), shape);
    assert_eq!(out[..shape.entries()], left[..]);
    img.right_table_into(&mut out).unwrap();
    assert_eq!(out[..shape.entries()], right[..]);
    for (u, v) in [(0, 0), (321, 17), (639, 479)] {
        let host = weldstereo_core::rectify::RemapTable::new(shape, &left).unwrap();
        let mut copy = vec![0i16; shape.entries()];
        let core = img.left_table_into(&mut copy).unwrap();
        assert_eq!(core.source(u, v), host.source(u, v));
    }

    assert_eq!(
        img.matcher(),
        &MatcherSettings::from_config(&band_config(0, 0))
    );
    assert_eq!(img.stereo_config(48), band_config(640, 48));
    let weld = sensor_image::weld_settings(&ProfileSettings {
        travel_mm_s: Some(6.0),
        ..ProfileSettings::default()
    });
    assert_eq!(img.weld(), &weld);
    assert_eq!(img.spec(), Some(&iso_spec()));
    let rules = img.spec().unwrap().rules::<8>(Joint::Fillet).unwrap();
    assert_eq!(rules.spec().undercut_max, Some(0.4));

    // Parsed back into parts, the writer gives the same bytes.
    let (mut l, mut r) = (vec![0; shape.entries()], vec![0; shape.entries()]);
    let parts = img.parts(&mut l, &mut r).unwrap();
    assert_eq!(encode(&parts), *bytes);

    // In place from an aligned copy: the same table.
    let mut words = vec![0u32; bytes.len() / 4];
    let aligned: &mut [u8] = bytemuck::cast_slice_mut(&mut words);
    aligned.copy_from_slice(bytes);
    let in_place = SensorImage::parse(aligned).unwrap();
    let t = in_place.left_table().unwrap();
    assert_eq!(t.source(100, 200), copied_source(&img, 100, 200));
    assert_eq!(t.bytes(), 2 * shape.entries());

    println!("640x480 mock image: {} bytes", bytes.len());
    let sizes: Vec<(u16, usize)> = img.sections().map(|s| (s.tag, s.payload.len())).collect();
    println!("sections: {sizes:?}");
}

fn copied_source(img: &SensorImage<'_>, u: usize, v: usize) -> Option<(i32, i32)> {
    let mut out = vec![0i16; img.geometry().shape.entries()];
    img.left_table_into(&mut out).unwrap().source(u, v)
}

#[test]
fn run_defaults_are_the_cores_and_the_small_image_round_trips() {
    assert_eq!(
        sensor_image::weld_settings(&ProfileSettings::default()),
        WeldSettings::default()
    );
    let mut tables = Default::default();
    let parts = small_parts(&mut tables);
    let bytes = encode(&parts);
    let img = parse(&bytes).unwrap();
    let (mut l, mut r) = (vec![0; 40], vec![0; 40]);
    let again = img.parts(&mut l, &mut r).unwrap();
    assert_eq!(again.geometry, parts.geometry);
    assert_eq!(again.left_table, parts.left_table);
    assert_eq!(again.right_table, parts.right_table);
    assert_eq!(again, parts);
    // The local box and an AWS spec with a nominal leg and nothing optional.
    let local = MatcherSettings {
        lr_max_diff: None,
        glare: None,
        ..MatcherSettings::from_config(&weldstereo_core::StereoConfig::local(64, 16))
    };
    let aws = SpecSettings {
        source: SpecSource {
            leg_nominal_mm: Some(6.0),
            ..SpecSource::standard(Standard::AwsD11 { thickness: 12.0 })
        },
        placed: false,
    };
    let parts = SensorImageParts {
        matcher: local,
        spec: Some(aws),
        ..parts
    };
    let bytes = encode(&parts);
    let img = parse(&bytes).unwrap();
    assert_eq!(img.matcher(), &local);
    assert_eq!(img.spec(), Some(&aws));
    // No spec: no spec section.
    let bytes = encode(&SensorImageParts {
        spec: None,
        ..parts
    });
    let img = parse(&bytes).unwrap();
    assert_eq!(img.spec(), None);
    assert!(img.sections().all(|s| s.tag != tag::SPEC));
}

#[test]
fn a_flipped_bit_anywhere_after_the_magic_and_version_is_a_checksum_error() {
    let bytes = small();
    for at in (6..8).chain(12..bytes.len()) {
        for bit in [0, 7] {
            let mut b = bytes.clone();
            b[at] ^= 1 << bit;
            match parse(&b) {
                Err(ImageError::Checksum { expected, found }) => assert_ne!(expected, found),
                other => panic!("byte {at} bit {bit}: {other:?}"),
            }
        }
    }
    // The length field: shorter is a checksum error, longer a truncation, odd a length error.
    let mut b = bytes.clone();
    b[8] ^= 4;
    assert!(matches!(
        parse(&b),
        Err(ImageError::Checksum { .. } | ImageError::Truncated { .. })
    ));
    b[8] ^= 5;
    assert!(matches!(parse(&b), Err(ImageError::Length { .. })));
}

#[test]
fn wrong_magic_is_bad_magic() {
    let mut bytes = small();
    bytes[0] = b'X';
    assert_eq!(parse(&bytes).unwrap_err(), ImageError::BadMagic);
    assert_eq!(parse(&[0xFF; 4096]).unwrap_err(), ImageError::BadMagic);
    assert_eq!(
        parse(b"\x89PNG\r\n\x1a\n....").unwrap_err(),
        ImageError::BadMagic
    );
    let e = parse(&[0; 64]).unwrap_err();
    assert_eq!(e.to_string(), "not a weldstereo sensor image (bad magic)");
}

#[test]
fn another_major_version_is_refused_before_anything_else() {
    let mut bytes = small();
    for major in [0u16, 2, 0xFFFF] {
        bytes[4..6].copy_from_slice(&major.to_le_bytes());
        assert_eq!(
            parse(&bytes).unwrap_err(),
            ImageError::Version { found: major }
        );
        // Even with a sealed checksum and a cut image.
        image::seal(&mut bytes).unwrap();
        assert_eq!(
            parse(&bytes[..8]).unwrap_err(),
            ImageError::Version { found: major }
        );
    }
    let e = ImageError::Version { found: 2 }.to_string();
    assert!(e.contains("version 2") && e.contains("version 1"), "{e}");
}

#[test]
fn a_newer_minor_with_unknown_sections_and_keys_parses() {
    let bytes = small();
    let expected = parse(&bytes).unwrap();
    let mut s = sections(&bytes);
    // An unknown optional section first and last, a longer geometry, unknown optional keys.
    s.insert(0, (0x0100, b"future".to_vec()));
    s.push((0x7FFF, vec![1, 2, 3]));
    s[1].1.extend([0xAB; 12]);
    for (t, p) in s.iter_mut() {
        if *t == tag::WELD || *t == tag::MATCHER || *t == tag::SPEC {
            p.extend(record(0x0100, kind::F64, &1.5f64.to_le_bytes()));
            p.splice(0..0, record(0x7ABC, 0x42, &[9; 7]));
        }
    }
    let mut b = assemble(&s);
    b[6] = 9;
    image::seal(&mut b).unwrap();
    let img = parse(&b).unwrap();
    assert_eq!(img.version(), (1, 9));
    assert_eq!(img.geometry(), expected.geometry());
    assert_eq!(img.matcher(), expected.matcher());
    assert_eq!(img.weld(), expected.weld());
    assert_eq!(img.spec(), expected.spec());
    let tags: Vec<u16> = img.sections().map(|s| s.tag).collect();
    assert_eq!(tags, [0x0100, 1, 2, 3, 0x10, 0x11, 0x12, 0x7FFF]);
    // Bytes after the image (the rest of a flash partition) are ignored.
    let mut flash = b.clone();
    flash.extend([0xFF; 1000]);
    assert_eq!(parse(&flash).unwrap().bytes(), &b[..]);
}

#[test]
fn a_1_0_image_without_the_keys_of_1_1_reads_with_their_defaults() {
    let mut tables = Default::default();
    let small = small_parts(&mut tables);
    let parts = SensorImageParts {
        weld: WeldSettings {
            tracking: false,
            positions: true,
            pool_fixed: Some(180),
            glare_fixed: Some(240),
            working_range_mm: (100.0, 300.0),
            ..small.weld
        },
        ..small
    };
    let bytes = encode(&parts);
    let img = parse(&bytes).unwrap();
    assert_eq!(img.weld(), &parts.weld);
    // The weld section as format 1.0 wrote it: the keys of 1.1 left out, minor 0.
    let mut old = edit_section(&bytes, tag::WELD, |p| {
        for key in 0x000C..=0x0011 {
            drop_record(p, key);
        }
    });
    old[6] = 0;
    image::seal(&mut old).unwrap();
    let img = parse(&old).unwrap();
    assert_eq!(img.version(), (1, 0));
    assert_eq!(
        img.weld(),
        &WeldSettings {
            tracking: true,
            positions: false,
            pool_fixed: None,
            glare_fixed: None,
            working_range_mm: weldstereo_core::sensor::WORKING_RANGE_MM,
            ..parts.weld
        }
    );
    // Six records more in 1.1: 48 bytes with both levels fixed (40 with them auto, a NONE
    // record being 4 bytes).
    let len = |b: &[u8]| {
        parse(b)
            .unwrap()
            .sections()
            .find(|s| s.tag == tag::WELD)
            .unwrap()
            .payload
            .len()
    };
    assert_eq!((len(&old), len(&bytes)), (104, 152));
}

#[test]
fn an_unknown_section_or_key_that_must_be_understood_is_refused() {
    let bytes = small();
    let mut s = sections(&bytes);
    s.push((MUST_UNDERSTAND | 0x0100, vec![0; 4]));
    assert_eq!(
        parse(&assemble(&s)).unwrap_err(),
        ImageError::UnknownSection { tag: 0x8100 }
    );
    let b = edit_section(&bytes, tag::WELD, |p| {
        p.extend(record(MUST_UNDERSTAND | 0x0042, kind::U32, &[0; 4]))
    });
    assert_eq!(
        parse(&b).unwrap_err(),
        ImageError::UnknownKey {
            tag: tag::WELD,
            key: 0x8042
        }
    );
}

#[test]
fn cut_at_every_length_is_an_error_never_a_panic() {
    for bytes in [small(), mock().1.clone()] {
        for n in 0..bytes.len() {
            let e = parse(&bytes[..n]).unwrap_err();
            let needed = if n < HEADER_LEN {
                HEADER_LEN
            } else {
                bytes.len()
            };
            assert_eq!(
                e,
                ImageError::Truncated {
                    needed,
                    available: n
                },
                "cut at {n}"
            );
        }
    }
    // Cut, the header's length made to match and the checksum sealed: the sections are short.
    let bytes = small();
    let spec_at = parse(&bytes)
        .unwrap()
        .sections()
        .find(|s| s.tag == tag::SPEC)
        .unwrap()
        .offset;
    let mut seed = 7u64;
    for _ in 0..200 {
        let n = HEADER_LEN + (next(&mut seed) as usize % (bytes.len() - HEADER_LEN)) / 4 * 4;
        let mut b = bytes[..n].to_vec();
        b[8..12].copy_from_slice(&(n as u32).to_le_bytes());
        image::seal(&mut b).unwrap();
        match parse(&b) {
            Err(ImageError::SectionOverrun { .. } | ImageError::MissingSection { .. }) => {}
            // Cut just before the optional spec: an image without one.
            Ok(img) => assert!(img.spec().is_none() && n == spec_at, "cut at {n}"),
            Err(e) => panic!("cut at {n}: {e:?}"),
        }
    }
}

#[test]
fn a_section_length_that_overruns_is_refused() {
    let bytes = small();
    let img = parse(&bytes).unwrap();
    for s in img.sections().collect::<Vec<_>>() {
        for len in [
            s.payload.len() as u32 + (bytes.len() - s.offset) as u32,
            u32::MAX,
            u32::MAX - 7,
        ] {
            let mut b = bytes.clone();
            b[s.offset + 4..s.offset + 8].copy_from_slice(&len.to_le_bytes());
            image::seal(&mut b).unwrap();
            assert_eq!(
                parse(&b).unwrap_err(),
                ImageError::SectionOverrun { tag: s.tag },
                "section {:#x} length {len}",
                s.tag
            );
        }
    }
    // A header cut by the image's end.
    let mut b = bytes.clone();
    b.extend([0x11, 0x00, 0, 0]);
    let n = b.len() as u32;
    b[8..12].copy_from_slice(&n.to_le_bytes());
    image::seal(&mut b).unwrap();
    assert_eq!(
        parse(&b).unwrap_err(),
        ImageError::SectionOverrun { tag: 0x0011 }
    );
}

#[test]
fn a_table_that_does_not_match_the_shape_is_refused() {
    let mut tables = Default::default();
    let parts = small_parts(&mut tables);
    let short = &parts.right_table[1..];
    let b = encode(&SensorImageParts {
        right_table: short,
        ..parts
    });
    assert_eq!(
        parse(&b).unwrap_err(),
        ImageError::TableSize {
            tag: tag::RIGHT_TABLE,
            expected: 80,
            found: 78
        }
    );
    // A step that makes another shape.
    let b = edit_section(&encode(&parts), tag::GEOMETRY, |p| p[16] = 3);
    assert_eq!(
        parse(&b).unwrap_err(),
        ImageError::TableSize {
            tag: tag::LEFT_TABLE,
            expected: 2 * 2 * 9 * 7,
            found: 80
        }
    );
    // An odd byte count.
    let b = edit_section(&encode(&parts), tag::LEFT_TABLE, |p| p.push(0));
    assert!(matches!(
        parse(&b).unwrap_err(),
        ImageError::TableSize {
            tag: tag::LEFT_TABLE,
            found: 81,
            ..
        }
    ));
}

#[test]
fn nan_and_infinity_are_refused_by_name() {
    let mut tables = Default::default();
    let parts = small_parts(&mut tables);
    let mut geometry = parts.geometry;
    geometry.q[2][3] = f64::NAN;
    let cases: Vec<(SensorImageParts<'_>, &str)> = vec![
        (SensorImageParts { geometry, ..parts }, "geometry.q"),
        (
            SensorImageParts {
                geometry: Geometry {
                    focal_px: f64::INFINITY,
                    ..parts.geometry
                },
                ..parts
            },
            "geometry.focal_px",
        ),
        (
            SensorImageParts {
                geometry: Geometry {
                    baseline_mm: f64::NAN,
                    ..parts.geometry
                },
                ..parts
            },
            "geometry.baseline_mm",
        ),
        (
            SensorImageParts {
                weld: WeldSettings {
                    travel_mm_s: Some(f64::NEG_INFINITY),
                    ..parts.weld
                },
                ..parts
            },
            "weld.travel_mm_s",
        ),
        (
            SensorImageParts {
                weld: WeldSettings {
                    behind_mm: f32::NAN,
                    ..parts.weld
                },
                ..parts
            },
            "weld.behind_mm",
        ),
        (
            SensorImageParts {
                spec: Some(SpecSettings {
                    source: SpecSource {
                        width_mm: Some(Tolerance {
                            nominal: 8.0,
                            minus: f32::NAN,
                            plus: 1.0,
                        }),
                        ..iso_spec().source
                    },
                    placed: true,
                }),
                ..parts
            },
            "spec.width_mm",
        ),
    ];
    for (p, field) in cases {
        let want = ImageError::NotFinite { field };
        assert_eq!(p.check(), Err(want), "{field}");
        assert_eq!(parse(&encode(&p)).unwrap_err(), want, "{field}");
    }
    let mut camera = parts.geometry.camera;
    camera.cx = f32::NAN;
    let p = SensorImageParts {
        geometry: Geometry {
            camera,
            ..parts.geometry
        },
        ..parts
    };
    assert_eq!(
        parse(&encode(&p)).unwrap_err(),
        ImageError::NotFinite {
            field: "geometry.camera"
        }
    );
}

#[test]
fn values_out_of_range_are_refused_by_name() {
    let mut tables = Default::default();
    let parts = small_parts(&mut tables);
    let weld = |w: WeldSettings| SensorImageParts { weld: w, ..parts };
    let w = parts.weld;
    let named: Vec<(SensorImageParts<'_>, &str)> = vec![
        (
            weld(WeldSettings {
                behind_mm: 25.0,
                ..w
            }),
            "weld.behind_mm",
        ),
        (weld(WeldSettings { slab_mm: 0.0, ..w }), "weld.slab_mm"),
        (
            weld(WeldSettings {
                smooth_frames: 0,
                ..w
            }),
            "weld.smooth_frames",
        ),
        (
            weld(WeldSettings {
                smooth_frames: 16,
                ..w
            }),
            "weld.smooth_frames",
        ),
        (
            weld(WeldSettings {
                band_above_mm: 0.0,
                ..w
            }),
            "weld.band_above_mm",
        ),
        (
            weld(WeldSettings {
                band_below_mm: -1.0,
                ..w
            }),
            "weld.band_below_mm",
        ),
        (
            weld(WeldSettings {
                travel_mm_s: Some(0.0),
                ..w
            }),
            "weld.travel_mm_s",
        ),
        (
            weld(WeldSettings {
                working_range_mm: (0.0, 400.0),
                ..w
            }),
            "weld.working_near_mm",
        ),
        (
            weld(WeldSettings {
                working_range_mm: (80.0, 80.0),
                ..w
            }),
            "weld.working_far_mm",
        ),
        (
            weld(WeldSettings {
                working_range_mm: (80.0, 20_000.0),
                ..w
            }),
            "weld.working_far_mm",
        ),
        (
            SensorImageParts {
                geometry: Geometry {
                    raw_width: 1,
                    ..parts.geometry
                },
                ..parts
            },
            "geometry.raw_width",
        ),
        (
            SensorImageParts {
                geometry: Geometry {
                    baseline_mm: -40.0,
                    ..parts.geometry
                },
                ..parts
            },
            "geometry.baseline_mm",
        ),
    ];
    for (p, field) in named {
        let want = ImageError::OutOfRange { field };
        assert_eq!(p.check(), Err(want), "{field}");
        assert_eq!(parse(&encode(&p)).unwrap_err(), want, "{field}");
    }
    // The fixed levels of 1.1 are grey levels.
    let bytes = encode(&parts);
    for (key, field) in [(0x000E, "weld.pool_fixed"), (0x000F, "weld.glare_fixed")] {
        let b = edit_section(&bytes, tag::WELD, |p| {
            set_record(p, key, kind::U32, &256u32.to_le_bytes())
        });
        assert_eq!(
            parse(&b).unwrap_err(),
            ImageError::OutOfRange { field },
            "{field}"
        );
    }
    let b = edit_section(&bytes, tag::WELD, |p| {
        set_record(p, 0x000C, kind::BOOL, &[2])
    });
    assert_eq!(
        parse(&b).unwrap_err(),
        ImageError::OutOfRange {
            field: "weld.tracking"
        }
    );
    let b = edit_section(&bytes, tag::WELD, |p| {
        set_record(p, 0x0010, kind::F32, &f32::NAN.to_le_bytes())
    });
    assert_eq!(
        parse(&b).unwrap_err(),
        ImageError::NotFinite {
            field: "weld.working_near_mm"
        }
    );
    let b = edit_section(&bytes, tag::WELD, |p| {
        set_record(p, 0x000D, kind::U32, &[0; 4])
    });
    assert_eq!(
        parse(&b).unwrap_err(),
        ImageError::KeyType {
            field: "weld.positions",
            kind: kind::U32,
            len: 4
        }
    );
    // Refused by the core's own checks.
    let mut g = parts.geometry;
    g.shape.step_log2 = 9;
    let t9 = vec![0i16; g.shape.entries()];
    let p = SensorImageParts {
        geometry: g,
        left_table: &t9,
        right_table: &t9,
        ..parts
    };
    assert_eq!(
        parse(&encode(&p)).unwrap_err(),
        ImageError::Geometry(ConfigError::TableStep { step_log2: 9 })
    );
    let sgm = MatcherSettings {
        aggregation: Aggregation::Sgm {
            p1: 50,
            p2: 20,
            gamma: 0,
            from_right: false,
        },
        ..parts.matcher
    };
    let p = SensorImageParts {
        matcher: sgm,
        ..parts
    };
    assert_eq!(
        parse(&encode(&p)).unwrap_err(),
        ImageError::Matcher(ConfigError::PenaltyOrder { p1: 50, p2: 20 })
    );
    let thin = SpecSettings {
        source: SpecSource::standard(Standard::Iso5817 {
            level: Level::B,
            thickness: 2.0,
        }),
        placed: false,
    };
    let p = SensorImageParts {
        spec: Some(thin),
        ..parts
    };
    assert_eq!(
        parse(&encode(&p)).unwrap_err(),
        ImageError::Spec(SpecError::ThinPlate(2.0))
    );
    // Q that cannot give depth.
    let mut g = parts.geometry;
    g.q[3][2] = 0.0;
    let p = SensorImageParts {
        geometry: g,
        ..parts
    };
    assert_eq!(
        parse(&encode(&p)).unwrap_err(),
        ImageError::OutOfRange {
            field: "geometry.q"
        }
    );
    // Records with values the fields cannot hold, and unknown codes.
    let bytes = encode(&parts);
    let cases: Vec<(u16, u16, u8, Vec<u8>, &str)> = vec![
        (
            tag::MATCHER,
            0x000E,
            kind::U32,
            300u32.to_le_bytes().to_vec(),
            "matcher.uniqueness_percent",
        ),
        (
            tag::MATCHER,
            0x0001,
            kind::U32,
            70000u32.to_le_bytes().to_vec(),
            "matcher.min_disparity",
        ),
        (
            tag::MATCHER,
            0x0007,
            kind::U32,
            2u32.to_le_bytes().to_vec(),
            "matcher.aggregation",
        ),
        (
            tag::MATCHER,
            0x0010,
            kind::U32,
            3u32.to_le_bytes().to_vec(),
            "matcher.subpixel",
        ),
        (tag::MATCHER, 0x0011, kind::BOOL, vec![2], "matcher.median"),
        (
            tag::WELD,
            0x000A,
            kind::U32,
            256u32.to_le_bytes().to_vec(),
            "weld.pool_level",
        ),
        (
            tag::SPEC,
            0x0001,
            kind::U32,
            9u32.to_le_bytes().to_vec(),
            "spec.standard",
        ),
        (tag::SPEC, 0x0002, kind::NONE, vec![], "spec.thickness_mm"),
    ];
    for (t, key, k, value, field) in cases {
        let b = edit_section(&bytes, t, |p| set_record(p, key, k, &value));
        assert_eq!(
            parse(&b).unwrap_err(),
            ImageError::OutOfRange { field },
            "{field}"
        );
    }
}

#[test]
fn missing_duplicate_and_malformed_parts_are_refused() {
    let bytes = small();
    // Each required section left out.
    for t in [
        tag::GEOMETRY,
        tag::LEFT_TABLE,
        tag::RIGHT_TABLE,
        tag::MATCHER,
        tag::WELD,
    ] {
        let s: Vec<_> = sections(&bytes)
            .into_iter()
            .filter(|(x, _)| *x != t)
            .collect();
        assert_eq!(
            parse(&assemble(&s)).unwrap_err(),
            ImageError::MissingSection { tag: t }
        );
    }
    let mut s = sections(&bytes);
    s.push(s[3].clone());
    assert_eq!(
        parse(&assemble(&s)).unwrap_err(),
        ImageError::DuplicateSection { tag: tag::MATCHER }
    );
    // Geometry one byte short of its layout.
    let b = edit_section(&bytes, tag::GEOMETRY, |p| {
        p.pop();
    });
    assert_eq!(
        parse(&b).unwrap_err(),
        ImageError::BadSection { tag: tag::GEOMETRY }
    );
    // A record that runs past its section.
    let b = edit_section(&bytes, tag::WELD, |p| {
        p.extend([0x01, 0x01, kind::F64, 8, 0, 0])
    });
    assert_eq!(
        parse(&b).unwrap_err(),
        ImageError::BadSection { tag: tag::WELD }
    );
    // Records: missing, twice, of the wrong kind or length.
    let b = edit_section(&bytes, tag::WELD, |p| drop_record(p, 0x0002));
    assert_eq!(
        parse(&b).unwrap_err(),
        ImageError::MissingKey {
            field: "weld.slab_mm"
        }
    );
    let b = edit_section(&bytes, tag::MATCHER, |p| drop_record(p, 0x000A));
    assert_eq!(
        parse(&b).unwrap_err(),
        ImageError::MissingKey {
            field: "matcher.sgm_p1"
        }
    );
    let b = edit_section(&bytes, tag::SPEC, |p| drop_record(p, 0x000B));
    assert_eq!(
        parse(&b).unwrap_err(),
        ImageError::MissingKey {
            field: "spec.placed"
        }
    );
    let b = edit_section(&bytes, tag::WELD, |p| {
        p.extend(record(0x0001, kind::F32, &[0; 4]))
    });
    assert_eq!(
        parse(&b).unwrap_err(),
        ImageError::DuplicateKey {
            tag: tag::WELD,
            key: 1
        }
    );
    let b = edit_section(&bytes, tag::WELD, |p| {
        set_record(p, 0x0001, kind::F64, &[0; 8])
    });
    assert_eq!(
        parse(&b).unwrap_err(),
        ImageError::KeyType {
            field: "weld.behind_mm",
            kind: kind::F64,
            len: 8
        }
    );
    let b = edit_section(&bytes, tag::WELD, |p| {
        set_record(p, 0x0004, kind::U32, &[0; 3])
    });
    assert_eq!(
        parse(&b).unwrap_err(),
        ImageError::KeyType {
            field: "weld.smooth_frames",
            kind: kind::U32,
            len: 3
        }
    );
    let b = edit_section(&bytes, tag::MATCHER, |p| {
        set_record(p, 0x0011, kind::NONE, &[])
    });
    assert_eq!(
        parse(&b).unwrap_err(),
        ImageError::KeyType {
            field: "matcher.median",
            kind: kind::NONE,
            len: 0
        }
    );
    // The header's length.
    for length in [0u32, 8, 17, 18] {
        let mut b = bytes.clone();
        b[8..12].copy_from_slice(&length.to_le_bytes());
        assert_eq!(parse(&b).unwrap_err(), ImageError::Length { length });
    }
}

#[test]
fn buffers_too_small_and_unaligned_tables_are_typed() {
    let mut tables = Default::default();
    let parts = small_parts(&mut tables);
    let n = image::encoded_len(&parts).unwrap();
    for len in [0, 15, 16, n / 2, n - 1] {
        assert_eq!(
            image::write(&parts, &mut vec![0; len]),
            Err(ImageError::BufferTooSmall { needed: n })
        );
    }
    let bytes = encode(&parts);
    let img = parse(&bytes).unwrap();
    assert_eq!(
        img.left_table_into(&mut [0; 39]).unwrap_err(),
        ImageError::BufferTooSmall { needed: 40 }
    );
    let mut words = vec![0u32; n / 4 + 1];
    let buf: &mut [u8] = bytemuck::cast_slice_mut(&mut words);
    buf[1..1 + n].copy_from_slice(&bytes);
    let odd = SensorImage::parse(&buf[1..1 + n]).unwrap();
    assert_eq!(odd.left_table().unwrap_err(), ImageError::Unaligned);
    assert!(odd.right_table_into(&mut [0; 40]).is_ok());
    buf[..n].copy_from_slice(&bytes);
    let even = SensorImage::parse(&buf[..n]).unwrap();
    assert!(even.left_table().is_ok() && even.right_table().is_ok());
}

#[test]
fn every_error_has_a_one_line_message() {
    let all = [
        ImageError::BadMagic,
        ImageError::Version { found: 3 },
        ImageError::Truncated {
            needed: 16,
            available: 3,
        },
        ImageError::Length { length: 9 },
        ImageError::Checksum {
            expected: 1,
            found: 2,
        },
        ImageError::SectionOverrun { tag: tag::WELD },
        ImageError::DuplicateSection { tag: 0x1234 },
        ImageError::UnknownSection { tag: 0x8100 },
        ImageError::MissingSection { tag: tag::GEOMETRY },
        ImageError::BadSection { tag: tag::SPEC },
        ImageError::TableSize {
            tag: tag::LEFT_TABLE,
            expected: 4,
            found: 2,
        },
        ImageError::UnknownKey {
            tag: tag::WELD,
            key: 0x8001,
        },
        ImageError::DuplicateKey {
            tag: tag::WELD,
            key: 1,
        },
        ImageError::MissingKey {
            field: "weld.slab_mm",
        },
        ImageError::KeyType {
            field: "weld.slab_mm",
            kind: 4,
            len: 8,
        },
        ImageError::NotFinite {
            field: "geometry.q",
        },
        ImageError::OutOfRange {
            field: "weld.behind_mm",
        },
        ImageError::Geometry(ConfigError::TableStep { step_log2: 9 }),
        ImageError::Matcher(ConfigError::ZeroWidth),
        ImageError::Spec(SpecError::Level),
        ImageError::BufferTooSmall { needed: 10 },
        ImageError::TooLarge,
        ImageError::Unaligned,
        ImageError::Mismatch {
            field: "spec.placed",
        },
    ];
    let mut texts: Vec<String> = all.iter().map(|e| e.to_string()).collect();
    for t in &texts {
        assert!(!t.is_empty() && !t.contains('\n'), "{t}");
    }
    texts.sort();
    texts.dedup();
    assert_eq!(texts.len(), all.len());
    let e: &dyn std::error::Error = &ImageError::BadMagic;
    assert!(e.source().is_none());
}

fn next(seed: &mut u64) -> u64 {
    // xorshift64*
    *seed ^= *seed >> 12;
    *seed ^= *seed << 25;
    *seed ^= *seed >> 27;
    seed.wrapping_mul(0x2545_F491_4F6C_DD1D)
}

/// Use every accessor of a parsed image.
fn exercise(img: &SensorImage<'_>) {
    let n = img.geometry().shape.entries();
    let (mut l, mut r) = (vec![0i16; n], vec![0i16; n]);
    let parts = img.parts(&mut l, &mut r).unwrap();
    parts.check().unwrap();
    let _ = img.left_table();
    let _ = img.right_table();
    img.stereo_config(16).validate().ok();
    img.geometry().reprojection().unwrap();
    if let Some(s) = img.spec() {
        s.rules::<4>(Joint::Butt).unwrap();
        let _ = s.rules::<4>(Joint::Fillet);
    }
    let _ = img.sections().count();
}

/// Apply `iterations` random mutations to `base` (seeded), parse each, use what parses: the
/// parses and the errors by kind.
fn fuzz(base: &[u8], iterations: usize, mut seed: u64) -> (usize, BTreeMap<String, usize>) {
    let (mut ok, mut errors) = (0, BTreeMap::<String, usize>::new());
    for i in 0..iterations {
        let mut b = base.to_vec();
        match next(&mut seed) % 6 {
            // A few random bytes.
            0 | 1 => {
                for _ in 0..1 + next(&mut seed) % 4 {
                    let at = next(&mut seed) as usize % b.len();
                    b[at] = next(&mut seed) as u8;
                }
            }
            // A word at a random aligned place: a length, a key, a value.
            2 => {
                let at = (next(&mut seed) as usize % (b.len() / 4)) * 4;
                let v = [0, 1, 0xFFFF, 0x8000_0000, u32::MAX, next(&mut seed) as u32]
                    [next(&mut seed) as usize % 6];
                b[at..at + 4].copy_from_slice(&v.to_le_bytes());
            }
            // A 16-bit field: a tag, a key, a kind and length.
            3 => {
                let at = (next(&mut seed) as usize % (b.len() / 2)) * 2;
                b[at..at + 2].copy_from_slice(&(next(&mut seed) as u16).to_le_bytes());
            }
            // Bytes removed or inserted, the length kept or fixed.
            4 => {
                let at = HEADER_LEN + next(&mut seed) as usize % (b.len() - HEADER_LEN);
                let n = 1 + next(&mut seed) as usize % 12;
                if next(&mut seed).is_multiple_of(2) {
                    b.drain(at..(at + n).min(b.len()));
                } else {
                    b.splice(at..at, std::iter::repeat_n(next(&mut seed) as u8, n));
                }
                if next(&mut seed).is_multiple_of(2) {
                    let len = b.len() as u32 / 4 * 4;
                    b[8..12].copy_from_slice(&len.to_le_bytes());
                }
            }
            // Cut anywhere.
            _ => {
                let n = next(&mut seed) as usize % b.len();
                b.truncate(n);
            }
        }
        // Most of the time past the checksum, so the sections' checks are reached.
        if i % 4 != 0 {
            let _ = image::seal(&mut b);
        }
        match SensorImage::parse(&b) {
            Ok(img) => {
                exercise(&img);
                ok += 1;
            }
            Err(e) => {
                let name = format!("{e:?}");
                let name = name.split([' ', '(']).next().unwrap_or("").to_string();
                *errors.entry(name).or_default() += 1;
                let _ = e.to_string();
            }
        }
    }
    (ok, errors)
}

#[test]
fn random_mutations_never_panic() {
    let (ok, errors) = fuzz(&small(), 5000, 0x5EED_1234_ABCD_0001);
    println!("small image: parsed {ok}, errors {errors:?}");
    // The mutations reach well past the checksum.
    for kind in [
        "Checksum",
        "Truncated",
        "SectionOverrun",
        "OutOfRange",
        "TableSize",
    ] {
        assert!(errors.contains_key(kind), "no {kind} in {errors:?}");
    }
    assert!(ok > 0, "{errors:?}");
    let (ok, errors) = fuzz(&mock().1, 1000, 0x5EED_1234_ABCD_0002);
    println!("mock image: parsed {ok}, errors {errors:?}");
}
