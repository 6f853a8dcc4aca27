//! The wire formats: round trips, and the decoders against a million random and mutated inputs
//! (no panic, every corrupted frame rejected, back in step at the next frame).

mod common;

use common::Lcg;
use embedded_can::{Frame, StandardId};
use weldstereo_core::quality::{Rule, Verdict};
use weldstereo_core::wire::isotp::{CanFrame, Link, Receiver, Rx, Sender, Tx};
use weldstereo_core::wire::{uart, Message, Profile, Status, VerdictMsg, WireFinding, MAX_POINTS};

fn opt(rng: &mut Lcg, range: i32) -> Option<i32> {
    (!rng.next().is_multiple_of(5)).then(|| (rng.next() % (2 * range as u32)) as i32 - range)
}

fn random_profile(rng: &mut Lcg) -> Profile {
    let mut p = Profile {
        seq: rng.next(),
        timestamp_us: (!rng.next().is_multiple_of(3)).then(|| (rng.next() as u64) << 8),
        frame: rng.next() % 100_000,
        verdict: [None, Some(Verdict::Pass), Some(Verdict::Fail)][(rng.next() % 3) as usize],
        fillet: rng.next().is_multiple_of(2),
        status: Status((rng.next() % (1 << 13)) as u16),
        rules: (rng.next() % (1 << 13)) as u16,
        freeze_row: rng
            .next()
            .is_multiple_of(2)
            .then(|| (rng.next() % 2000) as u16),
        profile_row: rng
            .next()
            .is_multiple_of(2)
            .then(|| (rng.next() % 2000) as u16),
        valid_e4: (rng.next() % 10_001) as u16,
        width_um: opt(rng, 30_000),
        height_um: opt(rng, 10_000),
        toe_left_cdeg: opt(rng, 18_000),
        toe_right_cdeg: opt(rng, 18_000),
        area_e3mm2: opt(rng, 100_000),
        undercut_left_um: opt(rng, 3_000),
        undercut_right_um: opt(rng, 3_000),
        center_offset_um: opt(rng, 20_000),
        throat_um: opt(rng, 10_000),
        convexity_um: opt(rng, 5_000),
        position_um: opt(rng, 1_000_000),
        x0_um: rng.next() as i32,
        dx_um: rng.next() as u16,
        z_scale_um: rng.next() as u16,
        z_offset_um: rng.next() as i32,
        ..Profile::default()
    };
    for _ in 0..rng.next() % 4 {
        let rule = Rule::ALL[(rng.next() % 13) as usize];
        let by_centi = (rng.next() % 10_000) as i32;
        p.findings.push(WireFinding { rule, by_centi }).unwrap();
    }
    let n = [0, 3, 64, 300, MAX_POINTS][(rng.next() % 5) as usize];
    for _ in 0..n {
        p.points.push(rng.next() as i16).unwrap();
    }
    p
}

#[test]
fn every_field_survives_the_round_trip() {
    let mut rng = Lcg(1);
    let mut buf = [0u8; Profile::MAX_LEN];
    let mut framed = [0u8; uart::MAX_FRAME];
    for _ in 0..5_000 {
        let p = random_profile(&mut rng);
        let n = p.encode(&mut buf).unwrap();
        assert_eq!(n, Profile::len_for(p.findings.len(), p.points.len()));
        assert_eq!(Profile::decode(&buf[..n]).as_ref(), Ok(&p));
        assert!(
            p.encode(&mut buf[..n - 1]).is_err(),
            "a short buffer is refused"
        );
        let m = uart::encode(&buf[..n], &mut framed).unwrap();
        assert!(m <= uart::frame_len(n));
        let mut rx = uart::Deframer::<{ uart::MAX_FRAME }>::new();
        let got = rx.push_all(&framed[1..m]).unwrap().unwrap();
        assert_eq!(Message::decode(got), Ok(Message::Profile(p.clone())));
        let v = p.verdict_msg();
        assert_eq!(Message::decode(&v.encode()), Ok(Message::Verdict(v)));
    }
}

#[test]
fn the_decoders_reject_out_of_range_fields() {
    let mut buf = [0u8; Profile::MAX_LEN];
    let n = Profile::default().encode(&mut buf).unwrap();
    // Every status bit has a meaning (14 and 15: locking, no-lock), so none is out of range.
    let cases: [(usize, u8); 5] = [(0, b'X'), (2, 2), (3, 9), (20, 4), (21, 2)];
    for (at, value) in cases {
        let mut bad = buf;
        bad[at] = value;
        assert!(Profile::decode(&bad[..n]).is_err(), "byte {at} = {value}");
    }
    assert!(Profile::decode(&buf[..n - 1]).is_err());
    assert!(Profile::decode(&buf[..n + 1]).is_err());
    let v = VerdictMsg::default().encode();
    for (at, value) in [(0, 0x13), (1, 4), (5, 0x40)] {
        let mut bad = v;
        bad[at] = value;
        assert!(
            VerdictMsg::decode(&bad).is_err(),
            "verdict byte {at} = {value}"
        );
    }
}

/// One mutation of a framed message: what was done and whether the frame itself changed.
fn mutate(rng: &mut Lcg, frame: &[u8], out: &mut Vec<u8>) -> bool {
    out.clear();
    match rng.next() % 5 {
        // Bit flips anywhere in the frame.
        0 => {
            out.extend_from_slice(frame);
            for _ in 0..1 + rng.next() % 3 {
                let at = (rng.next() as usize) % out.len();
                out[at] ^= 1 << (rng.next() % 8);
            }
            out != frame
        }
        // Cut off: the line dropped the tail (and with it the end delimiter).
        1 => {
            let keep = 1 + (rng.next() as usize) % (frame.len() - 1);
            out.extend_from_slice(&frame[..keep]);
            true
        }
        // Bytes lost from the middle.
        2 => {
            let at = 1 + (rng.next() as usize) % (frame.len() - 2);
            let lost = 1 + (rng.next() as usize) % 4;
            out.extend_from_slice(&frame[..at]);
            out.extend_from_slice(&frame[(at + lost).min(frame.len() - 1)..]);
            out != frame
        }
        // Garbage between frames: the frame itself is intact.
        3 => {
            for _ in 0..rng.next() % 40 {
                out.push(rng.next() as u8);
            }
            out.extend_from_slice(frame);
            false
        }
        // Garbage bytes inside the frame (non-zero: a zero right after the leading delimiter
        // would only be an empty frame before an intact one).
        _ => {
            let at = 1 + (rng.next() as usize) % (frame.len() - 2);
            out.extend_from_slice(&frame[..at]);
            for _ in 0..1 + rng.next() % 8 {
                out.push((rng.next() % 255 + 1) as u8);
            }
            out.extend_from_slice(&frame[at..]);
            true
        }
    }
}

#[test]
fn a_million_mutated_uart_frames_are_rejected_and_the_next_frame_is_received() {
    let mut rng = Lcg(7);
    let mut pool = Vec::new();
    for i in 0..64 {
        let mut p = random_profile(&mut rng);
        if i % 2 == 0 {
            // Most real profiles are short: many frames per second of fuzzing.
            p.points.truncate(40);
        }
        let mut msg = [0u8; Profile::MAX_LEN];
        let n = p.encode(&mut msg).unwrap();
        let mut framed = vec![0u8; uart::MAX_FRAME];
        let m = uart::encode(&msg[..n], &mut framed).unwrap();
        framed.truncate(m);
        pool.push((Message::Profile(p), framed));
    }
    let verdict = VerdictMsg::default();
    let mut framed = vec![0u8; 32];
    let m = uart::encode(&verdict.encode(), &mut framed).unwrap();
    framed.truncate(m);
    pool.push((Message::Verdict(verdict), framed));

    let mut rx = uart::Deframer::<{ uart::MAX_FRAME }>::new();
    let (mut mutated, mut corrupted, mut rejected, mut received) = (Vec::new(), 0u64, 0u64, 0u64);
    const INPUTS: u64 = 1_000_000;
    for _ in 0..INPUTS {
        let (msg, frame) = &pool[(rng.next() as usize) % pool.len()];
        let changed = mutate(&mut rng, frame, &mut mutated);
        corrupted += changed as u64;
        let mut good = 0;
        for &b in &mutated {
            match rx.push(b) {
                Some(Ok(m)) => {
                    let got = Message::decode(m).expect("a CRC-clean frame decodes");
                    assert!(!changed, "a corrupted frame was accepted");
                    assert_eq!(&got, msg);
                    good += 1;
                }
                Some(Err(_)) => rejected += 1,
                None => {}
            }
        }
        assert_eq!(
            good, !changed as u32,
            "an intact frame is received exactly once"
        );
        // The next clean frame always comes through, whatever came before it.
        let (next, frame) = &pool[(rng.next() as usize) % pool.len()];
        let mut got = None;
        for &b in frame {
            match rx.push(b) {
                Some(Ok(m)) => got = Some(Message::decode(m).unwrap()),
                Some(Err(_)) => rejected += 1,
                None => {}
            }
        }
        assert_eq!(got.as_ref(), Some(next), "back in step at the next frame");
        received += 1;
    }
    assert!(corrupted > INPUTS / 2 && rejected > corrupted * 9 / 10);
    assert_eq!(received, INPUTS);
}

#[test]
fn random_bytes_never_panic_a_decoder() {
    let mut rng = Lcg(11);
    let mut rx = uart::Deframer::<256>::new();
    let mut can = Receiver::<{ Profile::MAX_LEN }>::new();
    let mut accepted = 0;
    let mut bytes = [0u8; 64];
    for _ in 0..1_000_000 {
        let n = (rng.next() % 65) as usize;
        for b in &mut bytes[..n] {
            // Zeros often enough to end frames.
            *b = if rng.next().is_multiple_of(16) {
                0
            } else {
                rng.next() as u8
            };
        }
        for &b in &bytes[..n] {
            if let Some(Ok(m)) = rx.push(b) {
                accepted += 1;
                let _ = Message::decode(m);
            }
        }
        if let Rx::Message(m) = can.push(&bytes[..n]) {
            let _ = Message::decode(m);
        }
        let _ = Profile::decode(&bytes[..n]);
        let _ = VerdictMsg::decode(&bytes[..n.min(8)]);
    }
    assert_eq!(accepted, 0, "random bytes passed the CRC");
}

fn send(message: &[u8], link: Link, rx: &mut Receiver<{ Profile::MAX_LEN }>) -> Vec<u8> {
    let id = StandardId::new(0x6A0).unwrap().into();
    let mut tx = Sender::new(message, link).unwrap();
    let mut got = Vec::new();
    loop {
        match tx.poll::<CanFrame>(id) {
            Tx::Frame(Ok(f)) => {
                assert!(f.data().len() <= link.frame_len());
                match rx.push(f.data()) {
                    Rx::FlowControl(fc) => tx.on_flow_control(&fc).unwrap(),
                    Rx::Message(m) => got = m.to_vec(),
                    Rx::Nothing => {}
                    Rx::Error(e) => panic!("{e}"),
                }
            }
            Tx::Done => return got,
            other => panic!("{other:?}"),
        }
    }
}

#[test]
fn isotp_carries_every_length_on_classic_and_fd() {
    let mut rx = Receiver::new();
    for link in [Link::Classic, Link::Fd] {
        for len in 1..=Profile::MAX_LEN {
            let msg: Vec<u8> = (0..len).map(|i| (i * 7 + len) as u8).collect();
            assert_eq!(send(&msg, link, &mut rx), msg, "{link:?} {len}");
        }
    }
    assert_eq!(rx.aborted, 0);
}

#[test]
fn isotp_honours_block_size_and_refusal() {
    let id = StandardId::new(0x6A0).unwrap().into();
    let msg = [5u8; 100];
    let mut tx = Sender::new(&msg, Link::Classic).unwrap();
    assert!(matches!(tx.poll::<CanFrame>(id), Tx::Frame(Ok(_))));
    assert!(matches!(tx.poll::<CanFrame>(id), Tx::WaitFlowControl));
    // Block size 2, STmin 5 ms: two frames, then wait again.
    tx.on_flow_control(&[0x30, 2, 5]).unwrap();
    assert_eq!(tx.separation_us(), 5_000);
    assert!(matches!(tx.poll::<CanFrame>(id), Tx::Frame(Ok(_))));
    assert!(matches!(tx.poll::<CanFrame>(id), Tx::Frame(Ok(_))));
    assert!(matches!(tx.poll::<CanFrame>(id), Tx::WaitFlowControl));
    assert!(tx.on_flow_control(&[0x32, 0, 0]).is_err());
    assert!(matches!(tx.poll::<CanFrame>(id), Tx::Done));
    // A receiver too small for the message refuses it.
    let mut small = Receiver::<50>::new();
    let mut tx = Sender::new(&msg, Link::Classic).unwrap();
    let Tx::Frame(Ok(ff)) = tx.poll::<CanFrame>(id) else {
        panic!()
    };
    let Rx::FlowControl(fc) = small.push(ff.data()) else {
        panic!()
    };
    assert!(tx.on_flow_control(&fc).is_err());
}

#[test]
fn isotp_drops_a_transfer_with_a_lost_frame_and_takes_the_next() {
    let id = StandardId::new(0x6A0).unwrap().into();
    let msg: Vec<u8> = (0..60).collect();
    let mut rx = Receiver::<{ Profile::MAX_LEN }>::new();
    let mut tx = Sender::new(&msg, Link::Classic).unwrap();
    let mut frames = 0;
    let mut errors = 0;
    while let Tx::Frame(Ok(f)) = tx.poll::<CanFrame>(id) {
        frames += 1;
        if frames == 3 {
            continue; // lost on the bus
        }
        match rx.push(f.data()) {
            Rx::FlowControl(fc) => tx.on_flow_control(&fc).unwrap(),
            Rx::Message(_) => panic!("a message with a lost frame was accepted"),
            Rx::Error(_) => errors += 1,
            Rx::Nothing => {}
        }
    }
    assert!(errors > 0);
    assert_eq!(send(&msg, Link::Classic, &mut rx), msg);
}
