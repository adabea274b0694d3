//! Round trips, line numbers, header and field errors of the CSV reader and writer.

use super::*;
use crate::dataset::{Batch, Transition};

fn sample(n: usize, d: usize, n_actions: usize) -> Batch {
    let mut b = Batch::new(d, n_actions);
    let mut x = 0.123_456_789_f64;
    for i in 0..n {
        let s: Vec<f64> = (0..d).map(|k| (x * (k + 1) as f64).sin() * 1e3).collect();
        x = x * 1.618_033_988_749_895 + 0.1;
        let ns: Vec<f64> = (0..d).map(|k| (x / (k + 2) as f64).cos() / 7.0).collect();
        b.push(Transition {
            state: &s,
            action: i % n_actions,
            reward: if i % 3 == 0 { 1.0 } else { x.fract() / 3.0 },
            cost: if i % 5 == 0 { -0.0 } else { 1e-300 * i as f64 },
            next_state: &ns,
            done: i % 4 == 1,
        });
    }
    b
}

fn read_str(text: &str) -> Result<Batch, DatasetError> {
    read_csv_from(text.as_bytes(), "t.csv", None)
}

#[test]
fn round_trip_is_exact() {
    for (n, d, a) in [(1, 1, 1), (50, 2, 3), (200, 5, 4)] {
        let b = sample(n, d, a);
        let mut out = Vec::new();
        write_csv_to(&mut out, &b).expect("write");
        let back = read_csv_from(out.as_slice(), "mem", None).expect("read");
        assert_eq!(back, b);
        assert_eq!(back.fingerprint(), b.fingerprint());
        for (x, y) in back.states.iter().zip(&b.states) {
            assert_eq!(x.to_bits(), y.to_bits());
        }
    }
}

#[test]
fn extreme_values_round_trip() {
    let mut b = Batch::new(1, 1);
    for x in [f64::MAX, f64::MIN_POSITIVE, 5e-324, -0.0, 1e300, -1e-7, 0.1 + 0.2] {
        b.push(Transition {
            state: &[x],
            action: 0,
            reward: x,
            cost: -x,
            next_state: &[x],
            done: false,
        });
    }
    let mut out = Vec::new();
    write_csv_to(&mut out, &b).expect("write");
    let back = read_csv_from(out.as_slice(), "mem", None).expect("read");
    assert_eq!(back.fingerprint(), b.fingerprint());
}

#[test]
fn header_written_in_contract_order() {
    let b = sample(2, 2, 2);
    let mut out = Vec::new();
    write_csv_to(&mut out, &b).expect("write");
    let text = String::from_utf8(out).expect("utf8");
    let first = text.lines().next().expect("header");
    assert_eq!(
        first,
        "state_0,state_1,action,reward,cost,next_state_0,next_state_1,done"
    );
    assert_eq!(text.lines().count(), 3);
}

#[test]
fn n_actions_given_or_inferred() {
    let text = "state_0,action,reward,cost,next_state_0,done\n0,1,0,0,0,0\n0,0,0,0,0,1\n";
    assert_eq!(read_str(text).expect("read").n_actions, 2);
    let b = read_csv_from(text.as_bytes(), "t.csv", Some(5)).expect("read");
    assert_eq!(b.n_actions, 5);
}

fn line_of(err: DatasetError) -> u64 {
    match err {
        DatasetError::Field { line, .. } | DatasetError::Ragged { line, .. } => line,
        other => panic!("unexpected error {other}"),
    }
}

#[test]
fn line_numbers_survive_blank_lines_crlf_and_quotes() {
    let h = "state_0,action,reward,cost,next_state_0,done";
    let ok = "0,0,0,0,0,0";
    // blank lines before a bad row (LF)
    let t = format!("{h}\n{ok}\n\n\n0,0,x,0,0,0\n");
    assert_eq!(line_of(read_str(&t).expect_err("bad")), 5);
    // same with CRLF
    let t = format!("{h}\r\n{ok}\r\n\r\n\r\n0,0,x,0,0,0\r\n");
    assert_eq!(line_of(read_str(&t).expect_err("bad")), 5);
    // a quoted field spanning two lines, then a bad row
    let t = format!("{h}\n\"0\n\",0,0,0,0,0\n0,0,x,0,0,0\n");
    assert_eq!(line_of(read_str(&t).expect_err("bad")), 4);
    // the multi-line row itself is bad: its first line is reported
    let t = format!("{h}\n{ok}\n\n\"1\n2\",0,0,0,0,0\n");
    assert_eq!(line_of(read_str(&t).expect_err("bad")), 4);
    // last row without a trailing newline, after blank lines
    let t = format!("{h}\n{ok}\n\n\n0,0,0,0,0,2");
    assert_eq!(line_of(read_str(&t).expect_err("bad")), 5);
    // blank lines before the header
    let t = format!("\n\n{h}\n0,0,x,0,0,0\n");
    assert_eq!(line_of(read_str(&t).expect_err("bad")), 4);
    // ragged row after a blank line
    let t = format!("{h}\n\n{ok},7\n");
    assert_eq!(line_of(read_str(&t).expect_err("bad")), 3);
    // many blank lines, more than a read buffer holds
    let t = format!("{h}\n{ok}\n{}0,0,x,0,0,0\n", "\n".repeat(20_000));
    assert_eq!(line_of(read_str(&t).expect_err("bad")), 20_003);
    // a bad row far into a long file (several buffer refills)
    let t = format!("{h}\n{}0,0,x,0,0,0\n", format!("{ok}\r\n\r\n").repeat(5_000));
    assert_eq!(line_of(read_str(&t).expect_err("bad")), 10_002);
}

#[test]
fn utf8_bom_and_whitespace_are_tolerated() {
    let t = "\u{feff} state_0 , action,reward ,cost,next_state_0,done\n 1.5 , 2 ,0,0, -3 , TRUE \n";
    let b = read_str(t).expect("read");
    assert_eq!(b.states, vec![1.5]);
    assert_eq!(b.actions, vec![2]);
    assert_eq!(b.next_states, vec![-3.0]);
    assert_eq!(b.dones, vec![true]);
    assert_eq!(b.n_actions, 3);
}

#[test]
fn header_problems() {
    let e = read_str("state_0,state_0,action,reward,cost,next_state_0,done\n").expect_err("dup");
    assert!(
        matches!(
            e,
            DatasetError::DuplicateColumn {
                column: 2,
                first: 1,
                ..
            }
        ),
        "{e}"
    );
    let e = read_str("state_0,state_01,action,reward,cost,next_state_0,next_state_1,done\n").expect_err("odd name");
    assert!(matches!(e, DatasetError::BadColumnName { column: 2, .. }), "{e}");
    assert!(e.to_string().contains("state_1 (no leading zeros)"), "{e}");
    let e = read_str("   \n").expect_err("blank");
    assert!(
        matches!(
            e,
            DatasetError::Empty {
                header_found: false,
                ..
            }
        ),
        "{e}"
    );
    // state_label is an extra column, not a state
    let b = read_str("state_label,state_0,action,reward,cost,next_state_0,done\nx,1,0,0,0,0,0\n").expect("read");
    assert_eq!(b.state_dim, 1);
}

#[test]
fn inferred_action_count_is_capped() {
    let t = "state_0,action,reward,cost,next_state_0,done\n0,1000000,0,0,0,0\n";
    let e = read_str(t).expect_err("huge");
    assert!(
        matches!(
            e,
            DatasetError::ActionOutOfRange {
                action: 1_000_000,
                given: false,
                ..
            }
        ),
        "{e}"
    );
    let b = read_csv_from(t.as_bytes(), "t.csv", Some(2_000_000)).expect("given");
    assert_eq!(b.n_actions, 2_000_000);
}

#[test]
fn invalid_batches_are_not_written() {
    let mut b = sample(3, 2, 2);
    b.rewards[1] = f64::NAN;
    let e = write_csv_to(Vec::new(), &b).expect_err("nan");
    assert!(matches!(e, DatasetError::InvalidBatch { .. }), "{e}");
    let mut b = sample(3, 2, 2);
    b.states.pop();
    assert!(write_csv_to(Vec::new(), &b).is_err());
    let mut b = sample(3, 2, 2);
    b.n_actions = 1;
    assert!(write_csv_to(Vec::new(), &b).is_err());
    assert!(write_csv_to(Vec::new(), &Batch::new(0, 1)).is_err());
    // an empty batch with a state dimension gives a header-only file
    let mut out = Vec::new();
    write_csv_to(&mut out, &Batch::new(2, 1)).expect("empty");
    let e = read_csv_from(out.as_slice(), "mem", None).expect_err("empty");
    assert!(matches!(e, DatasetError::Empty { header_found: true, .. }), "{e}");
}
