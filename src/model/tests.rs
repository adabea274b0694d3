use super::record::RecordRef;
use super::*;
use crate::fitted_q::tests::{fig3_batch, policy_of};
use crate::hash::fnv1a64;
use crate::params::TrainParams;
use crate::policy::BudgetedPolicy;

fn model() -> Model {
    model_with(Vec::new())
}

fn model_with(floors: Vec<f64>) -> Model {
    model_of(TrainParams {
        floors,
        ..TrainParams::default()
    })
}

fn model_of(params: TrainParams) -> Model {
    let batch = fig3_batch();
    let params = TrainParams {
        budget_max: 5.0,
        gamma: 1.0,
        ..params
    };
    let policy = policy_of(&batch, params.clone());
    Model {
        info: TrainingInfo {
            bftq_version: env!("CARGO_PKG_VERSION").into(),
            params,
            data_fingerprint: format!("{:016x}", batch.fingerprint()),
            data_summary: batch.summary(),
            report: Default::default(),
        },
        policy,
    }
}

#[test]
fn round_trip_through_a_file() {
    let m = model();
    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("m.bftq");
    m.save(&path).expect("saves");
    let back = Model::load(&path).expect("loads");
    assert_eq!(back, m);
    assert_eq!(back.fingerprint().expect("fp"), m.fingerprint().expect("fp"));
}

#[test]
fn damaged_files_are_refused_with_the_reason() {
    let bytes = model().to_bytes().expect("encodes");
    let err = |b: &[u8]| Model::from_bytes(b, "m").expect_err("refused");
    assert!(matches!(err(b"hello world, not a model"), ModelError::NotAModel { .. }));
    assert!(matches!(err(&bytes[..bytes.len() - 1]), ModelError::Truncated { .. }));
    assert!(matches!(err(&bytes[..10]), ModelError::Truncated { .. }));
    let mut newer = bytes.clone();
    newer[8..12].copy_from_slice(&(FORMAT_VERSION + 1).to_le_bytes());
    let e = err(&newer);
    assert!(matches!(e, ModelError::NewerFormat { found, .. } if found == FORMAT_VERSION + 1));
    assert!(e.to_string().contains("newer"), "{e}");
    let mut flipped = bytes.clone();
    let mid = bytes.len() / 2;
    flipped[mid] ^= 0x40;
    let e = err(&flipped);
    assert!(matches!(e, ModelError::Corrupt { .. }), "{e}");
    assert!(e.to_string().contains("checksum"), "{e}");
    let mut longer = bytes.clone();
    longer.push(0);
    assert!(matches!(err(&longer), ModelError::Corrupt { .. }));
}

#[test]
fn inconsistent_models_are_refused() {
    // A policy whose parts disagree cannot be assembled.
    let p = model().policy;
    let mut names = p.action_names().to_vec();
    names.push("extra".into());
    let e = BudgetedPolicy::bftq(p.state_dim(), names, p.grid().to_vec(), p.variants().to_vec()).expect_err("refused");
    assert!(e.contains("models for 3 actions"), "{e}");
    let e = BudgetedPolicy::bftq(
        p.state_dim(),
        p.action_names().to_vec(),
        vec![0.0],
        p.variants().to_vec(),
    )
    .expect_err("refused");
    assert!(e.contains("grid"), "{e}");
    let mut m = model();
    m.info.params.budget_steps = 11;
    let e = Model::from_bytes(&m.to_bytes().expect("encodes"), "m").expect_err("refused");
    assert!(e.to_string().contains("grid"), "{e}");
}

#[test]
fn a_cost_bound_makes_a_format_3_file_that_serves_the_bound() {
    let version = |b: &[u8]| u32::from_le_bytes([b[8], b[9], b[10], b[11]]);
    for floors in [vec![], vec![1.0]] {
        let m = model_of(TrainParams {
            cost_kappa: 1.5,
            floors: floors.clone(),
            ..TrainParams::default()
        });
        assert_eq!(m.policy.cost_kappa(), 1.5);
        let bytes = m.to_bytes().expect("encodes");
        assert_eq!(version(&bytes), 3);
        let back = Model::from_bytes(&bytes, "m").expect("loads");
        assert_eq!(back, m);
        assert_eq!(
            (back.policy.cost_kappa(), back.policy.floors().len()),
            (1.5, floors.len() + 1)
        );
        // A build that reads formats 1 and 2 only would serve the mean: a
        // format 3 file without the bound, or the bound in format 2, is refused.
        let mut other = bytes.clone();
        other[8..12].copy_from_slice(&2u32.to_le_bytes());
        let e = Model::from_bytes(&other, "m").expect_err("refused");
        assert!(e.to_string().contains("cost_kappa"), "{e}");
    }
    // Without the bound, the bytes and fingerprint of a model are those
    // written before the setting existed: the record leaves it out.
    let plain = model();
    assert!(
        !serde_json::to_string(&plain.info.params)
            .expect("json")
            .contains("cost_kappa")
    );
    let mut bytes = plain.to_bytes().expect("encodes");
    bytes[8..12].copy_from_slice(&3u32.to_le_bytes());
    let e = Model::from_bytes(&bytes, "m").expect_err("refused");
    assert!(matches!(e, ModelError::Corrupt { .. }), "{e}");
    // A bound out of range is refused by training and by loading.
    let bad = TrainParams {
        cost_kappa: -1.0,
        ..TrainParams::default()
    };
    assert!(bad.check().expect_err("refused").to_string().contains("cost_kappa"));
    let ftq = TrainParams {
        cost_kappa: 1.0,
        algo: crate::params::Algorithm::Ftq,
        ..TrainParams::default()
    };
    assert!(ftq.check().is_err());
}

#[test]
fn price_floors_make_a_format_2_file_and_come_back_whole() {
    let plain = model();
    let floored = model_with(vec![1.0, 4.0]);
    let version = |m: &Model| {
        let b = m.to_bytes().expect("encodes");
        u32::from_le_bytes([b[8], b[9], b[10], b[11]])
    };
    // Without floors: format 1, as written before floors existed.
    assert_eq!((version(&plain), version(&floored)), (1, 2));
    let back = Model::from_bytes(&floored.to_bytes().expect("encodes"), "m").expect("loads");
    assert_eq!(back.policy.floors(), vec![0.0, 1.0, 4.0]);
    assert_eq!(back, floored);
    assert_ne!(floored.fingerprint().expect("fp"), plain.fingerprint().expect("fp"));
    // The settings and the variants must agree.
    let mut m = model_with(vec![1.0, 4.0]);
    m.info.params.floors = vec![1.0, 5.0];
    let e = Model::from_bytes(&m.to_bytes().expect("encodes"), "m").expect_err("refused");
    assert!(e.to_string().contains("price floors"), "{e}");
    // Floors out of order are refused as training would refuse them.
    let p = model_with(vec![1.0, 4.0]).policy;
    let mut variants = p.variants().to_vec();
    variants[1..].reverse();
    let e = BudgetedPolicy::bftq(p.state_dim(), p.action_names().to_vec(), p.grid().to_vec(), variants)
        .expect_err("refused");
    assert!(e.contains("increasing"), "{e}");
    // A format 2 header on a file without the variants is refused.
    let mut bytes = plain.to_bytes().expect("encodes");
    bytes[8..12].copy_from_slice(&2u32.to_le_bytes());
    let e = Model::from_bytes(&bytes, "m").expect_err("refused");
    assert!(matches!(e, ModelError::Corrupt { .. }), "{e}");
}

#[test]
fn the_shipped_model_reads_and_writes_back_its_own_bytes() {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("models/paper-5x5.bftq");
    let bytes = std::fs::read(&path).expect("reads");
    let m = Model::from_bytes(&bytes, "paper-5x5").expect("loads");
    assert!(
        m.to_bytes().expect("encodes") == bytes,
        "the shipped model does not write back its bytes"
    );
    assert_eq!(m.fingerprint().expect("fp"), "37cd4af6d2c28b35");
}

#[test]
fn a_failed_write_reports_the_device_and_leaves_no_file() {
    let m = model_with(vec![2.0]);
    // A real device that refuses every write: the OS's words come through.
    let full = std::fs::OpenOptions::new()
        .write(true)
        .open("/dev/full")
        .expect("/dev/full");
    let e = m.write_to(&full, "/dev/full").expect_err("no space");
    assert!(matches!(e, ModelError::Io { .. }), "{e}");
    assert!(
        e.to_string().starts_with("/dev/full: ") && e.to_string().contains("space"),
        "{e}"
    );
    // Streaming writes the bytes the checksum covers.
    let mut streamed = Vec::new();
    m.write_to(&mut streamed, "m").expect("writes");
    assert_eq!(Model::from_bytes(&streamed, "m").expect("loads"), m);
    let dir = tempfile::tempdir().expect("tempdir");
    let e = m.save(&dir.path().join("missing/m.bftq")).expect_err("no such folder");
    assert!(matches!(e, ModelError::Io { .. }), "{e}");
    assert_eq!(std::fs::read_dir(dir.path()).expect("lists").count(), 0);
}

#[test]
fn the_fingerprint_hashes_the_encoded_policy_settings_and_data() {
    for m in [model(), model_with(vec![1.0, 3.0])] {
        let (record, floored) = RecordRef::of(&m.policy, m.info.params.lambda);
        let mut bytes = postcard::to_stdvec(&record).expect("encodes");
        if !floored.is_empty() {
            bytes.extend(postcard::to_stdvec(&floored).expect("encodes"));
        }
        bytes.extend(postcard::to_stdvec(&m.info.params).expect("encodes"));
        bytes.extend(m.info.data_fingerprint.as_bytes());
        let expected = format!("{:016x}", fnv1a64(&bytes));
        assert_eq!(m.fingerprint().expect("fingerprints"), expected);
    }
}

#[test]
fn a_record_without_a_leaf_cap_reads_as_a_model_without_one() {
    use crate::params::ForestParams;
    let with_caps = |max_leaves, policy_max_leaves| {
        model_of(TrainParams {
            regressor: ForestParams {
                max_leaves,
                policy_max_leaves,
                ..ForestParams::default()
            },
            ..TrainParams::default()
        })
    };
    // The default caps are written and read back.
    let capped = with_caps(1024, Some(4096));
    let json = serde_json::to_string(&capped.info.params).expect("json");
    assert!(json.contains(r#""max_leaves":1024,"policy_max_leaves":4096"#), "{json}");
    let back = Model::from_bytes(&capped.to_bytes().expect("encodes"), "m").expect("loads");
    assert_eq!(back.info.params.regressor.max_leaves, 1024);
    assert_eq!(back.info.params.regressor.policy_max_leaves, Some(4096));
    // No cap is left out of the record, as by every build before the cap,
    // and a record without it is read as no cap, not as today's default:
    // such a file keeps its bytes and its fingerprint.
    let free = with_caps(0, None);
    let json = serde_json::to_string(&free.info.params).expect("json");
    assert!(!json.contains("max_leaves"), "{json}");
    let bytes = free.to_bytes().expect("encodes");
    let back = Model::from_bytes(&bytes, "m").expect("loads");
    assert_eq!(back.info.params.regressor.max_leaves, 0);
    assert_eq!(back.info.params.regressor.policy_max_leaves, None);
    assert_eq!(back.to_bytes().expect("encodes"), bytes);
    assert_eq!(back.fingerprint().expect("fp"), free.fingerprint().expect("fp"));
    assert_ne!(free.fingerprint().expect("fp"), capped.fingerprint().expect("fp"));
    // One cap for every forest (the record of a build before π and b had
    // their own) reads as that cap for π and b too, and keeps its bytes.
    let one = with_caps(4096, None);
    let json = serde_json::to_string(&one.info.params).expect("json");
    assert!(
        json.contains(r#""max_leaves":4096"#) && !json.contains("policy_max_leaves"),
        "{json}"
    );
    let bytes = one.to_bytes().expect("encodes");
    let back = Model::from_bytes(&bytes, "m").expect("loads");
    assert_eq!(back.info.params.regressor.policy_max_leaves, None);
    assert_eq!(back.to_bytes().expect("encodes"), bytes);
    // A config file without the keys takes the default caps; `null` gives
    // π and b the Q-functions' cap.
    let config: TrainParams = serde_json::from_str(r#"{"regressor": {"trees": 3}}"#).expect("config");
    assert_eq!(config.regressor.max_leaves, 1024);
    assert_eq!(config.regressor.policy_max_leaves, Some(4096));
    let config: TrainParams =
        serde_json::from_str(r#"{"regressor": {"max_leaves": 64, "policy_max_leaves": null}}"#).expect("config");
    assert_eq!(config.regressor.policy_max_leaves, None);
    let valid = config.check().expect("valid");
    assert_eq!(valid.forest().for_policy().get().max_leaves, 64);
}

fn lagrange_model(lambdas: Vec<f64>) -> Model {
    model_of(TrainParams {
        algo: crate::params::Algorithm::Lagrange,
        lambdas,
        ..TrainParams::default()
    })
}

#[test]
fn a_lagrangian_model_is_a_format_4_file_and_comes_back_whole() {
    let m = lagrange_model(vec![0.0, 2.0, 20.0]);
    let bytes = m.to_bytes().expect("encodes");
    assert_eq!(u32::from_le_bytes([bytes[8], bytes[9], bytes[10], bytes[11]]), 4);
    let back = Model::from_bytes(&bytes, "m").expect("loads");
    assert_eq!(back, m);
    assert_eq!(back.policy.floors(), vec![0.0, 2.0, 20.0]);
    // Fig. 3's a0 costs 2 from s1, a1 costs from s0 and s1: none is free.
    assert_eq!(back.policy.free_actions(), &[false, false]);
    assert_eq!(back.fingerprint().expect("fp"), m.fingerprint().expect("fp"));
    assert_ne!(
        m.fingerprint().expect("fp"),
        lagrange_model(vec![0.0, 2.0, 30.0]).fingerprint().expect("fp")
    );
    // The fingerprint covers the prices after the first and the free actions.
    let (record, tail) = RecordRef::of(&m.policy, m.info.params.lambda);
    let mut hashed = postcard::to_stdvec(&record).expect("encodes");
    hashed.extend(postcard::to_stdvec(&tail).expect("encodes"));
    hashed.extend(postcard::to_stdvec(&m.info.params).expect("encodes"));
    hashed.extend(m.info.data_fingerprint.as_bytes());
    assert_eq!(m.fingerprint().expect("fp"), format!("{:016x}", fnv1a64(&hashed)));
    // The settings and the prices must agree.
    let mut other = m.clone();
    other.info.params.lambdas = vec![0.0, 2.0, 25.0];
    let e = Model::from_bytes(&other.to_bytes().expect("encodes"), "m").expect_err("refused");
    assert!(e.to_string().contains("prices"), "{e}");
    // The tail is hashed: the same settings with another free action.
    let p = &m.policy;
    let mut free = p.free_actions().to_vec();
    free[1] = true;
    let flipped = Model {
        policy: BudgetedPolicy::lagrange(
            p.state_dim(),
            p.action_names().to_vec(),
            p.prices().to_vec(),
            free.clone(),
        )
        .expect("assembles"),
        ..m.clone()
    };
    assert_ne!(flipped.fingerprint().expect("fp"), m.fingerprint().expect("fp"));
    // Files whose parts disagree, checksums right: refused whole.
    let info = serde_json::to_vec(&m.info).expect("encodes");
    let ftq = model_of(TrainParams {
        algo: crate::params::Algorithm::Ftq,
        ..TrainParams::default()
    });
    let (ftq_record, _) = RecordRef::of(&ftq.policy, 0.0);
    let ftq_info = serde_json::to_vec(&ftq.info).expect("encodes");
    let record_bytes = postcard::to_stdvec(&record).expect("encodes");
    let tail_bytes = postcard::to_stdvec(&tail).expect("encodes");
    // The free flags (the tail's last field, a length then a byte each),
    // one too few.
    let mut short_free = tail_bytes.clone();
    let n = short_free.len();
    short_free[n - 3] = 1;
    short_free.truncate(n - 1);
    for (version, info, policy, tail, want) in [
        (1, &info, record_bytes.clone(), Vec::new(), "without its prices"),
        (
            4,
            &ftq_info,
            postcard::to_stdvec(&ftq_record).expect("encodes"),
            tail_bytes.clone(),
            "Lagrangian prices",
        ),
        (4, &info, record_bytes.clone(), short_free, "free-action flags"),
    ] {
        let file = craft(version, info, &[policy, tail].concat());
        let e = Model::from_bytes(&file, "m").expect_err("refused");
        assert!(
            matches!(e, ModelError::Invalid { .. }) && e.to_string().contains(want),
            "{want}: {e}"
        );
    }
    // Prices are refused out of order, in training as in a file.
    let bad = TrainParams {
        algo: crate::params::Algorithm::Lagrange,
        lambdas: vec![2.0, 1.0],
        ..TrainParams::default()
    };
    assert!(bad.check().expect_err("refused").to_string().contains("lambdas"));
    for (algo, lambdas, lambda) in [
        (crate::params::Algorithm::Lagrange, vec![], 0.0),
        (crate::params::Algorithm::Lagrange, vec![1.0], 3.0),
        (crate::params::Algorithm::Bftq, vec![1.0], 0.0),
    ] {
        let p = TrainParams {
            algo,
            lambdas,
            lambda,
            ..TrainParams::default()
        };
        assert!(p.check().is_err(), "{algo}");
    }
}

/// A model file around `info` and the policy's bytes, checksum right.
fn craft(version: u32, info: &[u8], policy: &[u8]) -> Vec<u8> {
    let mut payload = (info.len() as u64).to_le_bytes().to_vec();
    payload.extend_from_slice(info);
    payload.extend_from_slice(policy);
    let mut file = b"BFTQMODL".to_vec();
    file.extend(version.to_le_bytes());
    file.extend((payload.len() as u64).to_le_bytes());
    file.extend_from_slice(&payload);
    file.extend(fnv1a64(&payload).to_le_bytes());
    file
}

fn lagrange_model_with_trends(lambdas: Vec<f64>) -> Model {
    let mut p = TrainParams {
        algo: crate::params::Algorithm::Lagrange,
        lambdas,
        ..TrainParams::default()
    };
    p.regressor.leaf_trends = true;
    model_of(p)
}

#[test]
fn leaf_trends_make_a_format_5_file_and_come_back_whole() {
    let m = lagrange_model_with_trends(vec![0.0, 2.0, 20.0]);
    assert!(m.policy.prices().iter().all(|p| p.q.has_trends()));
    let bytes = m.to_bytes().expect("encodes");
    assert_eq!(u32::from_le_bytes([bytes[8], bytes[9], bytes[10], bytes[11]]), 5);
    let back = Model::from_bytes(&bytes, "m").expect("loads");
    assert_eq!(back, m);
    assert_eq!(back.fingerprint().expect("fp"), m.fingerprint().expect("fp"));
    // The same trees without trends: format 4, another fingerprint.
    let plain = lagrange_model(vec![0.0, 2.0, 20.0]);
    assert_ne!(plain.fingerprint().expect("fp"), m.fingerprint().expect("fp"));
    // Crafted files, checksums right, refused whole.
    let info = serde_json::to_vec(&m.info).expect("encodes");
    let (record, tail) = RecordRef::of(&m.policy, m.info.params.lambda);
    let head = [
        postcard::to_stdvec(&record).expect("encodes"),
        postcard::to_stdvec(&tail).expect("encodes"),
    ]
    .concat();
    let trends: Vec<Vec<Vec<Vec<f32>>>> = super::record::trends_of(&m.policy)
        .expect("trends")
        .iter()
        .map(|p| p.iter().map(|a| a.iter().map(|t| t.to_vec()).collect()).collect())
        .collect();
    let encoded = |t: &Vec<Vec<Vec<Vec<f32>>>>| [head.clone(), postcard::to_stdvec(t).expect("encodes")].concat();
    assert_eq!(
        Model::from_bytes(&craft(5, &info, &encoded(&trends)), "m").expect("loads"),
        m
    );
    let mut one_price_short = trends.clone();
    one_price_short.pop();
    let mut one_value_short = trends.clone();
    one_value_short[1][0][0].pop();
    let mut inverted = trends.clone();
    // The first leaf's box: centre, then its low corner (d = 3 here) and
    // its high one; a low corner above the high one.
    let d = m.policy.state_dim();
    inverted[0][0][0][d] = inverted[0][0][0][2 * d] + 1.0;
    for (t, want) in [
        (one_price_short, "2 prices of 3"),
        (one_value_short, "trends hold"),
        (inverted, "inverted"),
    ] {
        let e = Model::from_bytes(&craft(5, &info, &encoded(&t)), "m").expect_err("refused");
        assert!(
            matches!(e, ModelError::Invalid { .. }) && e.to_string().contains(want),
            "{want}: {e}"
        );
    }
    // The settings must say the leaves keep trends.
    let mut unsaid = m.info.clone();
    unsaid.params.regressor.leaf_trends = false;
    let unsaid = serde_json::to_vec(&unsaid).expect("encodes");
    let e = Model::from_bytes(&craft(5, &unsaid, &encoded(&trends)), "m").expect_err("refused");
    assert!(e.to_string().contains("leaf trends present"), "{e}");
    // Format 5's bytes read as format 4: the trends are left over.
    let e = Model::from_bytes(&craft(4, &info, &encoded(&trends)), "m").expect_err("refused");
    assert!(e.to_string().contains("bytes after the policy"), "{e}");
    // Only a Lagrangian model has them, and never with frozen trees.
    for p in [
        TrainParams::default(),
        TrainParams {
            algo: crate::params::Algorithm::Lagrange,
            lambdas: vec![0.0],
            freeze_after: 2,
            ..TrainParams::default()
        },
    ] {
        let mut p = p;
        p.regressor.leaf_trends = true;
        let e = p.check().expect_err("refused");
        assert!(e.to_string().contains("leaf_trends"), "{e}");
    }
}

#[test]
fn first_step_neighbours_make_a_format_6_file_and_come_back_whole() {
    for trends in [false, true] {
        let mut p = TrainParams {
            algo: crate::params::Algorithm::Lagrange,
            lambdas: vec![0.0, 2.0],
            start_neighbours: crate::params::StartNeighbours::Rows(2),
            ..TrainParams::default()
        };
        p.regressor.leaf_trends = trends;
        let m = model_of(p);
        let table = m.policy.start_table().expect("a table");
        // Two rows of each action (of its three).
        let d = m.policy.state_dim();
        assert!(
            table
                .actions
                .iter()
                .all(|r| (r.neighbours, r.states.len() / d) == (2, 3)),
            "{:?}",
            table
                .actions
                .iter()
                .map(|r| (r.neighbours, r.states.len() / d))
                .collect::<Vec<_>>()
        );
        let bytes = m.to_bytes().expect("encodes");
        assert_eq!(u32::from_le_bytes([bytes[8], bytes[9], bytes[10], bytes[11]]), 6);
        let back = Model::from_bytes(&bytes, "m").expect("loads");
        assert_eq!(back, m);
        assert_eq!(back.fingerprint().expect("fp"), m.fingerprint().expect("fp"));
        // The same prices without the table: another file, another fingerprint.
        let mut plain = m.info.params.clone();
        plain.start_neighbours = crate::params::StartNeighbours::Off;
        assert_ne!(model_of(plain).fingerprint().expect("fp"), m.fingerprint().expect("fp"));
        // The settings must say the model has the table, with its neighbours.
        let mut unsaid = m.clone();
        unsaid.info.params.start_neighbours = crate::params::StartNeighbours::Rows(1);
        let e = Model::from_bytes(&unsaid.to_bytes().expect("encodes"), "m").expect_err("refused");
        assert!(e.to_string().contains("disagree with start_neighbours 1"), "{e}");
        // Format 6 read as format 4 or 5: the table is left over or misread.
        let mut older = bytes.clone();
        older[8] = if trends { 5 } else { 4 };
        let body = older.len() - 8;
        let sum = fnv1a64(&older[20..body]);
        older[body..].copy_from_slice(&sum.to_le_bytes());
        assert!(Model::from_bytes(&older, "m").is_err());
    }
    // In a record or a config: "auto", a number, 0 for none (left out).
    for (json, want) in [
        (r#"{"start_neighbours": "auto"}"#, crate::params::StartNeighbours::Auto),
        (r#"{"start_neighbours": 12}"#, crate::params::StartNeighbours::Rows(12)),
        (r#"{"start_neighbours": 0}"#, crate::params::StartNeighbours::Off),
    ] {
        let p: TrainParams = serde_json::from_str(json).expect("reads");
        assert_eq!(p.start_neighbours, want, "{json}");
        let back = serde_json::to_string(&p).expect("writes");
        assert_eq!(
            back.contains("start_neighbours"),
            want != crate::params::StartNeighbours::Off,
            "{back}"
        );
        let again: TrainParams = serde_json::from_str(&back).expect("reads");
        assert_eq!(again.start_neighbours, want);
    }
    for bad in [r#""many""#, "-1", "7.5", "null"] {
        let e = serde_json::from_str::<TrainParams>(&format!(r#"{{"start_neighbours": {bad}}}"#)).expect_err("refused");
        assert!(e.to_string().contains(r#""auto" or a whole number"#), "{bad}: {e}");
    }
    // Only a Lagrangian model has one.
    let p = TrainParams {
        start_neighbours: crate::params::StartNeighbours::Auto,
        ..TrainParams::default()
    };
    let e = p.check().expect_err("refused");
    assert!(e.to_string().contains("start_neighbours"), "{e}");
}

#[test]
fn a_lagrangian_first_step_reads_its_prices_at_their_trends() {
    // The built-in world's start is the corner (0, 0) of its states.
    let world = crate::env::World::paper_5x5();
    let batch = crate::env::generate(&world, 3000, 4);
    let mut p = TrainParams {
        algo: crate::params::Algorithm::Lagrange,
        lambdas: vec![0.0],
        ..TrainParams::default()
    };
    p.regressor.leaf_trends = true;
    let trended = policy_of(&batch, p);
    let (mut means, mut trends) = (Vec::new(), Vec::new());
    let q = &trended.prices()[0].q;
    let grid = [0.0];
    q.predict(&world.start, 2, &grid, &mut means, &mut Default::default());
    q.predict_trends(&world.start, &grid, &mut trends);
    let mut rng = crate::rng::Rng::new(1);
    let b = trended
        .act(&world.start, 1.0, crate::policy::Mode::Fitted, &mut rng)
        .expect("acts");
    // One price: the first step plays its greedy action by the means and
    // reads its estimates from the trends.
    assert_eq!(b.action, crate::policy::greedy(&means, 0.0));
    let i = 2 * b.action;
    assert_eq!((b.expected_reward, b.expected_cost), (trends[i], trends[i + 1]));
    assert_ne!(trends[i + 1], means[i + 1]);
    // A later step reads the means.
    let later = trended
        .decide(
            &world.start,
            1.0,
            Some(b.floor.expect("a price").variant),
            crate::policy::Mode::Fitted,
            &mut rng,
        )
        .expect("acts");
    assert_eq!(later.expected_cost, means[i + 1]);
}
