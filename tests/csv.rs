//! The batch CSV format (docs/formats.md §1) through the public API, with real
//! files: every kind of bad input is rejected with its line and column.

use std::io::Write as _;
use std::path::{Path, PathBuf};

use bftq::dataset::{Batch, DatasetError, Transition, read_csv, read_csv_from, write_csv, write_csv_to};
use tempfile::TempDir;

const HEADER: &str = "state_0,state_1,action,reward,cost,next_state_0,next_state_1,done";

/// Writes `text` to `name` in a fresh temporary directory.
fn file(text: &str, name: &str) -> (TempDir, PathBuf) {
    let dir = tempfile::tempdir().expect("temp dir");
    let path = dir.path().join(name);
    let mut f = std::fs::File::create(&path).expect("create");
    f.write_all(text.as_bytes()).expect("write");
    (dir, path)
}

/// Reads `text` from a real file named `batch.csv`, expecting an error.
fn read_err(text: &str, n_actions: Option<usize>) -> (DatasetError, String) {
    let (_dir, path) = file(text, "batch.csv");
    let err = read_csv(&path, n_actions).expect_err("the input should be rejected");
    let msg = err.to_string();
    // Every message names the file.
    assert!(msg.contains(&path.display().to_string()), "{msg}");
    (err, msg)
}

fn read_ok(text: &str, n_actions: Option<usize>) -> Batch {
    let (_dir, path) = file(text, "batch.csv");
    read_csv(&path, n_actions).expect("the input should be accepted")
}

/// A good file with rows 2 and 3, then `bad` as line 4.
fn with_bad_row(bad: &str) -> String {
    format!("{HEADER}\n0.5,1.5,0,0,0,0.6,1.6,0\n-1,2e-3,1,1,0,0,0,1\n{bad}\n0,0,0,0,0,0,0,0\n")
}

/// Asserts a `Field` error at `line`, `column` (1-based) named `name`.
fn assert_field(text: &str, line: u64, column: usize, name: &str, expected: &str, found: &str) {
    let (err, msg) = read_err(text, None);
    match &err {
        DatasetError::Field {
            line: l,
            column: c,
            name: n,
            expected: e,
            found: f,
            ..
        } => {
            assert_eq!((*l, *c, n.as_str()), (line, column, name), "{msg}");
            assert_eq!(*e, expected, "{msg}");
            assert_eq!(f, found, "{msg}");
        }
        other => panic!("expected a Field error, got {other:?}"),
    }
    assert!(msg.contains(&format!("line {line}, column {column} ({name})")), "{msg}");
    assert!(
        msg.contains(&format!("expected {expected}, found \"{found}\"")),
        "{msg}"
    );
}

#[test]
fn example_message_reads_well() {
    let text = format!("{HEADER}\n0,0,0,abc,0,0,0,0\n");
    let (_dir, path) = file(&text, "batch.csv");
    let err = read_csv(&path, None).expect_err("bad");
    assert_eq!(
        err.to_string(),
        format!(
            "{}, line 2, column 4 (reward): expected a finite number, found \"abc\"",
            path.display()
        )
    );
    // the same through a reader with a given source name
    let err = read_csv_from(text.as_bytes(), "batch.csv", None).expect_err("bad");
    assert_eq!(
        err.to_string(),
        "batch.csv, line 2, column 4 (reward): expected a finite number, found \"abc\""
    );
}

#[test]
fn missing_column() {
    for (drop, name) in [
        ("action", "action"),
        ("reward", "reward"),
        ("cost", "cost"),
        ("done", "done"),
        ("next_state_1", "next_state_1"),
    ] {
        let header: Vec<&str> = HEADER.split(',').filter(|c| *c != drop).collect();
        let row = vec!["0"; header.len()].join(",");
        let (err, msg) = read_err(&format!("{}\n{row}\n", header.join(",")), None);
        match &err {
            DatasetError::MissingColumn { line, column, .. } => {
                assert_eq!((*line, column.as_str()), (1, name), "{msg}");
            }
            other => panic!("expected MissingColumn, got {other:?}"),
        }
        assert!(
            msg.contains(&format!("line 1 (header): missing column \"{name}\"")),
            "{msg}"
        );
    }
    // no state column at all
    let (err, msg) = read_err("action,reward,cost,done\n0,0,0,0\n", None);
    assert!(
        matches!(&err, DatasetError::MissingColumn { line: 1, column, .. } if column == "state_0"),
        "{msg}"
    );
}

#[test]
fn non_numeric() {
    assert_field(
        &with_bad_row("0,0,0,abc,0,0,0,0"),
        4,
        4,
        "reward",
        "a finite number",
        "abc",
    );
    assert_field(
        &with_bad_row("0,0,0,0,1..2,0,0,0"),
        4,
        5,
        "cost",
        "a finite number",
        "1..2",
    );
    assert_field(
        &with_bad_row("x,0,0,0,0,0,0,0"),
        4,
        1,
        "state_0",
        "a finite number",
        "x",
    );
    assert_field(
        &with_bad_row("0,0,0,0,0,0,,0"),
        4,
        7,
        "next_state_1",
        "a finite number",
        "",
    );
}

#[test]
fn nan_is_rejected() {
    assert_field(
        &with_bad_row("0,NaN,0,0,0,0,0,0"),
        4,
        2,
        "state_1",
        "a finite number",
        "NaN",
    );
    assert_field(
        &with_bad_row("0,0,0,nan,0,0,0,0"),
        4,
        4,
        "reward",
        "a finite number",
        "nan",
    );
}

#[test]
fn inf_is_rejected() {
    assert_field(
        &with_bad_row("0,0,0,0,inf,0,0,0"),
        4,
        5,
        "cost",
        "a finite number",
        "inf",
    );
    assert_field(
        &with_bad_row("0,0,0,0,0,-Infinity,0,0"),
        4,
        6,
        "next_state_0",
        "a finite number",
        "-Infinity",
    );
    // overflowing literals parse to infinity: rejected too
    assert_field(
        &with_bad_row("1e999,0,0,0,0,0,0,0"),
        4,
        1,
        "state_0",
        "a finite number",
        "1e999",
    );
}

#[test]
fn action_out_of_range_with_n_actions_given() {
    let (err, msg) = read_err(&with_bad_row("0,0,3,0,0,0,0,0"), Some(3));
    match &err {
        DatasetError::ActionOutOfRange {
            line,
            column,
            name,
            action,
            limit,
            given,
            ..
        } => {
            assert_eq!((*line, *column, name.as_str()), (4, 3, "action"), "{msg}");
            assert_eq!((*action, *limit, *given), (3, 3, true), "{msg}");
        }
        other => panic!("expected ActionOutOfRange, got {other:?}"),
    }
    assert!(msg.contains("line 4, column 3 (action)"), "{msg}");
    assert!(
        msg.contains("expected an action index in 0..3 (n_actions = 3), found 3"),
        "{msg}"
    );
    // in range: accepted, and n_actions is the given value
    let b = read_ok(&with_bad_row("0,0,2,0,0,0,0,0"), Some(3));
    assert_eq!(b.n_actions, 3);
    // not given: inferred as the largest index + 1
    let b = read_ok(&with_bad_row("0,0,6,0,0,0,0,0"), None);
    assert_eq!(b.n_actions, 7);
}

#[test]
fn negative_or_fractional_action() {
    let expected = "a non-negative integer action index";
    assert_field(&with_bad_row("0,0,-1,0,0,0,0,0"), 4, 3, "action", expected, "-1");
    assert_field(&with_bad_row("0,0,2.0,0,0,0,0,0"), 4, 3, "action", expected, "2.0");
    assert_field(&with_bad_row("0,0,,0,0,0,0,0"), 4, 3, "action", expected, "");
}

#[test]
fn ragged_rows() {
    for (bad, found) in [("0,0,0,0,0,0,0", 7), ("0,0,0,0,0,0,0,0,0", 9), ("0,0,0,0,0,0,0,0,", 9)] {
        let (err, msg) = read_err(&with_bad_row(bad), None);
        match &err {
            DatasetError::Ragged {
                line,
                expected,
                found: f,
                ..
            } => {
                assert_eq!((*line, *expected, *f), (4, 8, found), "{msg}");
            }
            other => panic!("expected Ragged, got {other:?}"),
        }
        assert!(msg.contains("line 4: expected 8 fields"), "{msg}");
        assert!(msg.contains(&format!("found {found}")), "{msg}");
    }
}

#[test]
fn bad_done_value() {
    let expected = "0, 1, true or false";
    assert_field(&with_bad_row("0,0,0,0,0,0,0,2"), 4, 8, "done", expected, "2");
    assert_field(&with_bad_row("0,0,0,0,0,0,0,yes"), 4, 8, "done", expected, "yes");
    assert_field(&with_bad_row("0,0,0,0,0,0,0,1.0"), 4, 8, "done", expected, "1.0");
}

#[test]
fn state_column_gap() {
    let text = "state_0,state_2,action,reward,cost,next_state_0,next_state_2,done\n0,0,0,0,0,0,0,0\n";
    let (err, msg) = read_err(text, None);
    match &err {
        DatasetError::StateColumnGap {
            line, column, found, ..
        } => {
            assert_eq!((*line, column.as_str()), (1, "state_1"), "{msg}");
            assert_eq!(found, "state_0, state_2", "{msg}");
        }
        other => panic!("expected StateColumnGap, got {other:?}"),
    }
    assert!(msg.contains("line 1 (header): missing column \"state_1\""), "{msg}");
    // a gap at the start
    let text = "state_1,action,reward,cost,next_state_1,done\n0,0,0,0,0,0\n";
    let (err, msg) = read_err(text, None);
    assert!(
        matches!(&err, DatasetError::StateColumnGap { line: 1, column, .. } if column == "state_0"),
        "{msg}"
    );
}

#[test]
fn next_state_mismatch() {
    // one next_state too few
    let text = "state_0,state_1,action,reward,cost,next_state_0,done\n0,0,0,0,0,0,0\n";
    let (err, msg) = read_err(text, None);
    assert!(
        matches!(&err, DatasetError::MissingColumn { line: 1, column, .. } if column == "next_state_1"),
        "{msg}"
    );
    assert!(
        msg.contains("line 1 (header): missing column \"next_state_1\""),
        "{msg}"
    );
    // one next_state too many
    let text = "state_0,action,reward,cost,next_state_0,next_state_1,done\n0,0,0,0,0,0,0\n";
    let (err, msg) = read_err(text, None);
    match &err {
        DatasetError::UnmatchedNextState {
            line,
            column,
            name,
            index,
            state_dim,
            ..
        } => {
            assert_eq!((*line, *column, name.as_str()), (1, 6, "next_state_1"), "{msg}");
            assert_eq!((*index, *state_dim), (1, 1), "{msg}");
        }
        other => panic!("expected UnmatchedNextState, got {other:?}"),
    }
    assert!(msg.contains("line 1, column 6 (next_state_1)"), "{msg}");
}

#[test]
fn duplicate_column() {
    let text = "state_0,action,reward,cost,next_state_0,done,reward\n0,0,0,0,0,0,0\n";
    let (err, msg) = read_err(text, None);
    match &err {
        DatasetError::DuplicateColumn {
            line,
            column,
            name,
            first,
            ..
        } => {
            assert_eq!((*line, *column, name.as_str(), *first), (1, 7, "reward", 3), "{msg}");
        }
        other => panic!("expected DuplicateColumn, got {other:?}"),
    }
    assert!(
        msg.contains("line 1, column 7 (reward): duplicate column, already at column 3"),
        "{msg}"
    );
}

#[test]
fn empty_file() {
    let (err, msg) = read_err("", None);
    assert!(
        matches!(
            err,
            DatasetError::Empty {
                header_found: false,
                ..
            }
        ),
        "{msg}"
    );
    assert!(msg.contains("no transitions"), "{msg}");
    let (err, msg) = read_err(&format!("{HEADER}\n"), None);
    assert!(matches!(err, DatasetError::Empty { header_found: true, .. }), "{msg}");
    assert!(msg.contains("no transitions"), "{msg}");
    let (err, msg) = read_err(&format!("{HEADER}\n\n\n"), None);
    assert!(matches!(err, DatasetError::Empty { header_found: true, .. }), "{msg}");
}

#[test]
fn missing_file_names_the_file() {
    let dir = tempfile::tempdir().expect("temp dir");
    let path = dir.path().join("nope.csv");
    let err = read_csv(&path, None).expect_err("missing");
    assert!(matches!(&err, DatasetError::Io { path: p, .. } if p == &path), "{err}");
    assert!(err.to_string().contains("nope.csv"), "{err}");
}

#[test]
fn blank_lines_keep_line_numbers() {
    let text = format!("{HEADER}\n0,0,0,0,0,0,0,0\n\n\n0,0,0,0,0,0,0,x\n");
    let (err, msg) = read_err(&text, None);
    assert!(matches!(err, DatasetError::Field { line: 5, column: 8, .. }), "{msg}");
    assert!(msg.contains("line 5, column 8 (done)"), "{msg}");
    // and the good rows around blank lines are all kept
    let b = read_ok(&format!("{HEADER}\n0,0,0,0,0,0,0,0\n\n1,1,1,1,1,1,1,1\n\n"), None);
    assert_eq!(b.len(), 2);
}

#[test]
fn extra_columns_are_ignored() {
    let text = "episode,step,state_0,action,reward,cost,next_state_0,done,propensity\n\
                7,0,0.5,1,1,0,0.75,0,0.3\n\
                7,1,0.75,0,0,1,1.25,1,not-a-number\n";
    let b = read_ok(text, None);
    assert_eq!(b.state_dim, 1);
    assert_eq!(b.n_actions, 2);
    assert_eq!(b.states, vec![0.5, 0.75]);
    assert_eq!(b.actions, vec![1, 0]);
    assert_eq!(b.rewards, vec![1.0, 0.0]);
    assert_eq!(b.costs, vec![0.0, 1.0]);
    assert_eq!(b.next_states, vec![0.75, 1.25]);
    assert_eq!(b.dones, vec![false, true]);
}

#[test]
fn columns_in_another_order() {
    let text = "done,next_state_1,cost,state_1,action,next_state_0,reward,state_0\n\
                1,4,0.5,2,1,3,-1,1\n";
    let b = read_ok(text, None);
    assert_eq!(b.state_dim, 2);
    let t = b.get(0);
    assert_eq!(t.state, &[1.0, 2.0]);
    assert_eq!(t.next_state, &[3.0, 4.0]);
    assert_eq!((t.action, t.reward, t.cost, t.done), (1, -1.0, 0.5, true));
    // an error there names the column where it is
    let (err, msg) = read_err("done,next_state_0,cost,action,reward,state_0\n0,0,0,0,0,z\n", None);
    assert!(matches!(err, DatasetError::Field { line: 2, column: 6, .. }), "{msg}");
    assert!(msg.contains("column 6 (state_0)"), "{msg}");
}

#[test]
fn true_false_done_values() {
    let text = format!(
        "{HEADER}\n0,0,0,0,0,0,0,true\n0,0,0,0,0,0,0,False\n0,0,0,0,0,0,0,TRUE\n0,0,0,0,0,0,0,1\n0,0,0,0,0,0,0,0\n"
    );
    let b = read_ok(&text, None);
    assert_eq!(b.dones, vec![true, false, true, true, false]);
}

fn sample(n: usize) -> Batch {
    let mut b = Batch::new(2, 3);
    for i in 0..n {
        let x = i as f64;
        b.push(Transition {
            state: &[x / 3.0, (x * 0.7).sin()],
            action: i % 3,
            reward: (i % 2) as f64,
            cost: x.sqrt() / 10.0,
            next_state: &[x / 7.0, -x * 1e-9],
            done: i % 5 == 0,
        });
    }
    b
}

#[test]
fn file_round_trip() {
    let b = sample(500);
    let dir = tempfile::tempdir().expect("temp dir");
    let path: &Path = &dir.path().join("b.csv");
    write_csv(path, &b).expect("write");
    let back = read_csv(path, None).expect("read");
    assert_eq!(back, b);
    assert_eq!(back.fingerprint(), b.fingerprint());
    // the writer form gives the same bytes
    let mut mem = Vec::new();
    write_csv_to(&mut mem, &b).expect("write");
    assert_eq!(std::fs::read(path).expect("read"), mem);
}
