//! The checkpoint writer against a real database: checkpoints of several
//! sessions are saved together, and a round that fails saves none of them
//! and gives every session its frames back.

use common::app::{Backend, spawn_app};
use common::both_backends;
use common::wire::{calibrate_on, fixture};
use gaitq::kinematics::FrameAngles;
use gaitq::session::{SessionRecord, SessionStatus};
use gaitq::storage::{CheckpointWriter, Store, StoredFrame};
use std::time::Duration;

fn frames(seqs: std::ops::RangeInclusive<u64>) -> Vec<StoredFrame> {
    seqs.map(|seq| {
        let mut angles = FrameAngles::default();
        angles.joints[2] = Some([seq as f64, -1.5, 0.25]);
        StoredFrame::new(seq, seq as i64 * 10_000, &angles, &[None; 7])
    })
    .collect()
}

async fn open_session(store: &Store, id: &str, calibration_id: &str) -> SessionRecord {
    let record = SessionRecord {
        session_id: id.into(),
        patient_id: "p-ckpt".into(),
        calibration_id: calibration_id.into(),
        label: "checkpoints".into(),
        status: SessionStatus::Open,
        started_at_us: 1,
        ended_at_us: None,
        lease_expires_us: 0,
        frames_expired_at_us: None,
        state: Default::default(),
    };
    store.create_session(&record, None).await.unwrap();
    record
}

async fn session(store: &Store, id: &str) -> SessionRecord {
    store.get_session(id).await.unwrap().unwrap()
}

/// A session's stored frames and accepted count.
async fn stored(store: &Store, id: &str) -> (Vec<StoredFrame>, u64) {
    let accepted = session(store, id).await.state.accepted;
    (store.load_frames(id).await.unwrap(), accepted)
}

async fn checkpoints_are_saved_together_or_not_at_all(b: Backend) {
    let Some(app) = spawn_app(b).await else {
        return;
    };
    let cal = calibrate_on(&app, "p-ckpt", &fixture("synthetic/gait_noisefree.csv")).await;
    let store = app.store.clone();
    let mut a = open_session(&store, "s-a", &cal.calibration_id).await;
    let mut b2 = open_session(&store, "s-b", &cal.calibration_id).await;
    // A long linger: everything below is handed over well within it.
    let writer = CheckpointWriter::spawn(
        store.clone(),
        Duration::from_millis(300),
        Default::default(),
    );

    a.state.accepted = 10;
    b2.state.accepted = 5;
    let pa = writer.submit(&store, a.clone(), frames(1..=10), false);
    let pb = writer.submit(&store, b2.clone(), frames(1..=5), false);
    assert!(pa.result().await.is_ok());
    assert!(pb.result().await.is_ok());
    assert_eq!(stored(&store, "s-a").await, (frames(1..=10), 10));
    assert_eq!(stored(&store, "s-b").await, (frames(1..=5), 5));

    // A checkpoint the database refuses (a chunk stored before, sent again)
    // fails its round: the other session's checkpoint in the same round is
    // not saved either, and each gets back exactly the frames it handed
    // over.
    a.state.accepted = 20;
    let pa = writer.submit(&store, a.clone(), frames(11..=20), false);
    let pg = writer.submit(&store, b2.clone(), frames(1..=3), false);
    let (ea, back_a) = pa.result().await.unwrap_err();
    let (_, back_g) = pg.result().await.unwrap_err();
    assert_eq!(back_a, frames(11..=20));
    assert_eq!(back_g, frames(1..=3));
    assert_eq!(stored(&store, "s-b").await, (frames(1..=5), 5));
    assert!(
        ea.to_string()
            .contains("checkpoint of session s-a was not saved"),
        "{ea}"
    );
    assert_eq!(stored(&store, "s-a").await, (frames(1..=10), 10));

    // A session this server does not hold (a ghost here; one that another
    // server took over, in life) is left alone; the round's others are saved.
    let mut ghost = a.clone();
    ghost.session_id = "s-ghost".into();
    let pg = writer.submit(&store, ghost, frames(1..=3), false);
    let (eg, back_g) = pg.result().await.unwrap_err();
    assert_eq!(back_g, frames(1..=3));
    assert!(eg.to_string().contains("held by another server"), "{eg}");

    // The writer goes on after a failed round.
    let pa = writer.submit(&store, a.clone(), back_a, true);
    assert!(pa.result().await.is_ok());
    assert_eq!(stored(&store, "s-a").await, (frames(1..=20), 20));

    drop(writer);

    // An urgent checkpoint (its stream is about to wait for it) does not
    // wait out the linger, and takes the round's others along.
    let writer =
        CheckpointWriter::spawn(store.clone(), Duration::from_secs(600), Default::default());
    a.state.accepted = 25;
    b2.state.accepted = 6;
    let pb = writer.submit(&store, b2.clone(), frames(6..=6), false);
    let pa = writer.submit(&store, a.clone(), frames(21..=25), true);
    let both = async { (pa.result().await.is_ok(), pb.result().await.is_ok()) };
    let done = tokio::time::timeout(Duration::from_secs(60), both).await;
    assert_eq!(done, Ok((true, true)), "the round waited for its linger");
    assert_eq!(stored(&store, "s-a").await, (frames(1..=25), 25));
    assert_eq!(stored(&store, "s-b").await, (frames(1..=6), 6));
    app.finish().await;
}

both_backends!(checkpoints_are_saved_together_or_not_at_all);

/// Two servers on one database: a session one of them holds cannot be
/// resumed by the other until its lease runs out, and then the first may
/// no longer write it.
async fn a_session_is_held_by_one_server_at_a_time(b: Backend) {
    use gaitq::live::open::{OpenError, OpenRequest, open};
    use gaitq::storage::Lease;
    let Some(app) = spawn_app(b).await else {
        return;
    };
    let cal = calibrate_on(&app, "p-lease", &fixture("synthetic/gait_noisefree.csv")).await;
    let lease = |owner: &str, ms: u64| Lease {
        owner: owner.into(),
        duration: Duration::from_millis(ms),
    };
    let a = app.store.with_lease(lease("server-a", 30_000));
    let b2 = app.store.with_lease(lease("server-b", 30_000));
    let start = OpenRequest {
        patient_id: "p-lease",
        calibration_id: Some(&cal.calibration_id),
        ..OpenRequest::default()
    };
    let (held, _) = open(&a, &start, None).await.unwrap();
    let resume = OpenRequest {
        resume_session_id: Some(&held.session_id),
        ..start.clone()
    };
    match open(&b2, &resume, None).await {
        Err(e @ OpenError::Held { .. }) => {
            let text = e.to_string();
            assert!(
                text.contains("is open on a server whose lease on it runs until 20"),
                "{text}"
            );
        }
        other => panic!("{:?}", other.map(|(r, _)| r.status)),
    }
    assert_eq!(
        b2.get_session(&held.session_id)
            .await
            .unwrap()
            .unwrap()
            .status,
        SessionStatus::Open
    );

    // A server that stops renewing: its lease runs out, the session reads
    // as interrupted, another server resumes it, and the first is refused.
    let short = app.store.with_lease(lease("server-c", 200));
    let (mut lapsed, _) = open(&short, &start, None).await.unwrap();
    tokio::time::sleep(Duration::from_millis(400)).await;
    let seen = b2.get_session(&lapsed.session_id).await.unwrap().unwrap();
    assert_eq!(seen.status, SessionStatus::Interrupted);
    let resume_lapsed = OpenRequest {
        resume_session_id: Some(&lapsed.session_id),
        ..start.clone()
    };
    let (taken, _) = open(&b2, &resume_lapsed, None).await.unwrap();
    assert_eq!(taken.status, SessionStatus::Open);
    lapsed.state.accepted = 99;
    let e = short
        .save_session_with_frames(&lapsed, &frames(1..=3), None)
        .await
        .unwrap_err();
    assert!(e.to_string().contains("held by another server"), "{e}");
    let now = b2.get_session(&lapsed.session_id).await.unwrap().unwrap();
    assert_eq!(now.state.accepted, 0, "the first server wrote nothing");
    assert!(b2.load_frames(&lapsed.session_id).await.unwrap().is_empty());
    app.finish().await;
}

common::both_backends!(a_session_is_held_by_one_server_at_a_time);

/// An interrupted session's gait figures are saved after its final save;
/// a resume on the same server in between owns the session, and the late
/// figures must not write the old end over it.
async fn late_figures_do_not_overwrite_a_resumed_session(b: Backend) {
    use gaitq::live::open::{OpenRequest, open};
    let Some(app) = spawn_app(b).await else {
        return;
    };
    let cal = calibrate_on(&app, "p-late", &fixture("synthetic/gait_noisefree.csv")).await;
    let start = OpenRequest {
        patient_id: "p-late",
        calibration_id: Some(&cal.calibration_id),
        ..OpenRequest::default()
    };
    let (mut ended, _) = open(&app.store, &start, None).await.unwrap();
    ended.status = SessionStatus::Interrupted;
    ended.ended_at_us = Some(5_000_000);
    ended.state.accepted = 3;
    app.store
        .save_session_with_frames(&ended, &frames(1..=3), None)
        .await
        .unwrap();
    // No resume yet: the figures are saved.
    // (The last timestamp stands for the figures: both are in the state.)
    ended.state.last_timestamp_us = Some(111);
    assert!(app.store.save_ended_state(&ended).await.unwrap());
    let now = session(&app.store, &ended.session_id).await;
    assert_eq!(
        (now.status, now.state.last_timestamp_us),
        (SessionStatus::Interrupted, Some(111))
    );

    let resume = OpenRequest {
        resume_session_id: Some(&ended.session_id),
        ..start.clone()
    };
    let (resumed, _) = open(&app.store, &resume, None).await.unwrap();
    assert_eq!(resumed.status, SessionStatus::Open);
    ended.state.last_timestamp_us = Some(222);
    assert!(!app.store.save_ended_state(&ended).await.unwrap());
    let now = session(&app.store, &ended.session_id).await;
    assert_eq!(
        (now.status, now.ended_at_us, now.state.last_timestamp_us),
        (SessionStatus::Open, None, Some(111)),
        "the resumed session is as its resume left it"
    );
    app.finish().await;
}

common::both_backends!(late_figures_do_not_overwrite_a_resumed_session);
