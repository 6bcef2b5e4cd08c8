//! Erasing a patient (GDPR Art. 17): afterwards no row of it is left in
//! any table but the audit log (counted with SQL on the database itself),
//! its reads are NOT_FOUND, its id cannot be registered again; a token
//! without the scope erases nothing; a live session blocks it, and a
//! session starting at the same moment either wins (and blocks it) or is
//! refused.
use super::*;

const ERASE: &str = "gaitq.patients.erase";

/// A file database (SQLite) or a fresh PostgreSQL one, and its URL for
/// the test's own SQL.
async fn database(b: Backend, name: &str) -> Option<(String, Option<(String, String)>)> {
    let file = crate::process::tmp(&format!("{name}-{}.db", uuid::Uuid::new_v4().simple()));
    fresh_database(b, &format!("sqlite://{}?mode=rwc", file.display())).await
}

/// Rows per table that belong to `patient` of clinic-a (`sessions`: its
/// frames' sessions), counted on the database.
async fn rows(url: &str, patient: &str, sessions: &[String]) -> Vec<(&'static str, i64)> {
    sqlx::any::install_default_drivers();
    let db = sqlx::AnyPool::connect(url).await.unwrap();
    let mut out = Vec::new();
    for table in ["patients", "calibrations", "sessions", "audit_events"] {
        let n: i64 = sqlx::query_scalar(sqlx::AssertSqlSafe(format!(
            "SELECT COUNT(*) FROM {table} WHERE tenant_id = 'clinic-a' AND patient_id = $1"
        )))
        .bind(patient)
        .fetch_one(&db)
        .await
        .unwrap();
        out.push((table, n));
    }
    let mut frames = 0;
    for s in sessions {
        let n: i64 = sqlx::query_scalar(
            "SELECT COUNT(*) FROM session_frames WHERE tenant_id = 'clinic-a' AND session_id = $1",
        )
        .bind(s)
        .fetch_one(&db)
        .await
        .unwrap();
        frames += n;
    }
    out.push(("session_frames", frames));
    let erasures: i64 = sqlx::query_scalar(
        "SELECT COUNT(*) FROM audit_events WHERE tenant_id = 'clinic-a' AND patient_id = $1 \
         AND action = 'delete' AND outcome = 0",
    )
    .bind(patient)
    .fetch_one(&db)
    .await
    .unwrap();
    out.push(("erasure rows", erasures));
    db.close().await;
    out
}

fn erase(patient: &str) -> pb::ErasePatientRequest {
    pb::ErasePatientRequest {
        patient_id: patient.into(),
    }
}

async fn a_patient_is_erased_everywhere_but_the_audit_log(b: Backend) {
    let pki = Pki::new();
    let Some((url, pg)) = database(b, "erase").await else {
        return;
    };
    let sql_url = match &pg {
        Some((base, name)) => format!("{}/{name}", &base[..base.rfind('/').unwrap()]),
        None => url.clone(),
    };
    let app = spawn_app_at(url, pg, pki.config(false).await).await;
    let all = pki.credentials(Some(pki.token("clinic-a", ALL_SCOPES, 300)), None);
    let mut c = client(&app, &all).await;
    let s1 = stream_session(&mut c, "p-erase", "walk").await.unwrap();
    let s2 = stream_session(&mut c, "p-erase", "walk again")
        .await
        .unwrap();
    let kept = stream_session(&mut c, "p-kept", "walk").await.unwrap();
    let ids = [s1.session_id.clone(), s2.session_id.clone()];
    let before = rows(&sql_url, "p-erase", &ids).await;
    assert_eq!(
        &before[..3],
        [("patients", 1), ("calibrations", 2), ("sessions", 2)]
    );
    assert!(before[4].1 > 0, "{before:?}");

    // Every scope but erasure's: refused, and nothing deleted.
    let denied = c.erase_patient(erase("p-erase")).await.unwrap_err();
    assert_eq!(denied.code(), Code::PermissionDenied);
    let after_denied = rows(&sql_url, "p-erase", &ids).await;
    assert_eq!(after_denied[..3], before[..3]);
    assert_eq!(after_denied[4], before[4]);

    let eraser = pki.credentials(Some(pki.token("clinic-a", ERASE, 300)), None);
    let answer = client(&app, &eraser)
        .await
        .erase_patient(erase("p-erase"))
        .await
        .unwrap()
        .into_inner();
    assert_eq!(
        (answer.calibrations, answer.sessions, answer.frames),
        (2, 2, 400)
    );
    let after = rows(&sql_url, "p-erase", &ids).await;
    for (table, n) in &after {
        match *table {
            "audit_events" => assert!(*n >= 6, "the audit log keeps every row: {after:?}"),
            "erasure rows" => assert_eq!(*n, 1, "{after:?}"),
            _ => assert_eq!(*n, 0, "{table}: {after:?}"),
        }
    }
    // Its reads are not found; its audit trail still answers, the erasure
    // first (newest first), with the counts.
    let missing = c
        .get_session(pb::GetSessionRequest {
            session_id: s1.session_id.clone(),
        })
        .await
        .unwrap_err();
    assert_eq!(missing.code(), Code::NotFound);
    let listed = c
        .list_sessions(pb::ListSessionsRequest {
            patient_id: "p-erase".into(),
            ..Default::default()
        })
        .await
        .unwrap_err();
    assert_eq!(listed.code(), Code::NotFound);
    let cal = c
        .get_calibration(pb::GetCalibrationRequest {
            calibration_id: s1.calibration_id.clone(),
        })
        .await
        .unwrap_err();
    assert_eq!(cal.code(), Code::NotFound);
    let events = c
        .list_audit_events(pb::ListAuditEventsRequest {
            patient_id: "p-erase".into(),
            ..Default::default()
        })
        .await
        .unwrap()
        .into_inner()
        .events;
    let erasures: Vec<_> = events
        .iter()
        .filter(|e| e.rpc == "ErasePatient" && e.outcome == 0)
        .collect();
    assert_eq!(erasures.len(), 1, "{events:?}");
    assert_eq!(erasures[0].action, "delete");
    assert_eq!(
        erasures[0].reason,
        "erased: 2 calibrations, 2 sessions, 400 frames"
    );
    // The calls before it are still there: the sessions' streams.
    assert!(
        events
            .iter()
            .any(|e| e.rpc == "ComputeJointAngles" && e.session_id == s1.session_id)
    );
    // The id is not registered again, by either way in.
    let again = c
        .register_patient(pb::RegisterPatientRequest {
            patient_id: "p-erase".into(),
        })
        .await
        .unwrap_err();
    assert_eq!(again.code(), Code::AlreadyExists, "{again:?}");
    assert_eq!(Reason::of(&again), Some(Reason::PatientErased));
    assert!(
        again.message().contains("was erased at"),
        "{}",
        again.message()
    );
    let recalibrated = stream_session(&mut c, "p-erase", "walk").await.unwrap_err();
    assert_eq!(recalibrated.code(), Code::AlreadyExists);
    // Erasing it again: NOT_FOUND, which a platform that lost the first
    // answer takes as done.
    let twice = client(&app, &eraser)
        .await
        .erase_patient(erase("p-erase"))
        .await
        .unwrap_err();
    assert_eq!(twice.code(), Code::NotFound);
    // The other patient is untouched.
    let other = c
        .get_session(pb::GetSessionRequest {
            session_id: kept.session_id.clone(),
        })
        .await
        .unwrap()
        .into_inner();
    assert_eq!(other.frames_accepted, 200);
    app.finish().await;
}

/// Opens a session of `patient` and sends a batch; the stream's sender
/// and responses, or the refusal.
async fn start_session(
    app: &TestApp,
    patient: &str,
) -> Result<
    (
        tokio::sync::mpsc::Sender<pb::JointAnglesRequest>,
        tonic::Streaming<pb::JointAnglesResponse>,
    ),
    tonic::Status,
> {
    let (tx, rx) = tokio::sync::mpsc::channel(8);
    tx.send(requests::session_start(patient, "race", None))
        .await
        .unwrap();
    let rec = rec();
    tx.send(requests::session_frames(requests::recording_frames(
        &rec,
        0..50,
    )))
    .await
    .unwrap();
    let mut stream = app
        .client
        .clone()
        .compute_joint_angles(tokio_stream::wrappers::ReceiverStream::new(rx))
        .await?
        .into_inner();
    match stream.next().await {
        Some(Ok(_)) => Ok((tx, stream)),
        Some(Err(s)) => Err(s),
        None => Err(tonic::Status::unknown("no answer")),
    }
}

async fn a_live_session_blocks_an_erasure_and_a_racing_start_is_one_or_the_other(b: Backend) {
    let Some(app) = spawn_app(b).await else {
        return;
    };
    let rec = rec();
    calibrate_on(&app, "p-live", &rec).await;
    let (tx, stream) = start_session(&app, "p-live").await.unwrap();
    let mut c = app.client.clone();
    let live = c.erase_patient(erase("p-live")).await.unwrap_err();
    assert_eq!(live.code(), Code::FailedPrecondition, "{live:?}");
    let sessions = c
        .list_sessions(pb::ListSessionsRequest {
            patient_id: "p-live".into(),
            ..Default::default()
        })
        .await
        .unwrap()
        .into_inner()
        .sessions;
    assert!(
        live.message().contains(&sessions[0].session_id),
        "{}",
        live.message()
    );
    drop((tx, stream));
    // Once it has ended, the erasure goes through.
    let mut erased = None;
    for _ in 0..100 {
        match c.erase_patient(erase("p-live")).await {
            Ok(r) => {
                erased = Some(r.into_inner());
                break;
            }
            Err(s) if s.code() == Code::FailedPrecondition => {
                tokio::time::sleep(std::time::Duration::from_millis(50)).await
            }
            Err(s) => panic!("{s:?}"),
        }
    }
    assert_eq!(erased.expect("erased once the session ended").sessions, 1);

    // A start and an erasure at once: one wins, never both.
    let (mut starts, mut erasures) = (0, 0);
    for i in 0..8 {
        let patient = format!("p-race-{i}");
        calibrate_on(&app, &patient, &rec).await;
        let mut c = app.client.clone();
        let (started, erased) = tokio::join!(
            start_session(&app, &patient),
            c.erase_patient(erase(&patient))
        );
        let exists = app.store.patient_exists(&patient).await.unwrap();
        match (started, erased) {
            (Ok(_live), Err(e)) => {
                assert_eq!(e.code(), Code::FailedPrecondition, "{e:?}");
                assert!(exists);
                starts += 1;
            }
            (Err(s), Ok(r)) => {
                assert_eq!(s.code(), Code::NotFound, "{s:?}");
                assert_eq!(r.into_inner().sessions, 0);
                assert!(!exists);
                erasures += 1;
            }
            (s, e) => panic!("a start and an erasure of {patient}: {s:?} and {e:?}"),
        }
    }
    eprintln!("race: {starts} starts won, {erasures} erasures won");
    app.finish().await;
}

/// `gaitq patient erase`: a `--confirm` that is not the id sends nothing;
/// the id twice erases.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_cli_erases_only_what_was_typed_twice() {
    let app = spawn_app(Backend::Sqlite).await.unwrap();
    calibrate_on(&app, "p-cli", &rec()).await;
    let server = format!("http://{}", app.addr);
    let run = |confirm: &'static str| {
        let server = server.clone();
        tokio::task::spawn_blocking(move || {
            crate::process::gaitq(&[
                "patient",
                "erase",
                "--server",
                &server,
                "--patient",
                "p-cli",
                "--confirm",
                confirm,
            ])
        })
    };
    let refused = run("p-cl").await.unwrap();
    assert!(!refused.status.success());
    let err = String::from_utf8_lossy(&refused.stderr);
    assert!(err.contains("nothing was sent"), "{err}");
    assert!(app.store.patient_exists("p-cli").await.unwrap());
    let calls = app
        .store
        .list_audit(&Default::default(), 100, None)
        .await
        .unwrap();
    assert!(calls.iter().all(|r| r.rpc != "ErasePatient"), "{calls:?}");
    let done = run("p-cli").await.unwrap();
    assert!(
        done.status.success(),
        "{}",
        String::from_utf8_lossy(&done.stderr)
    );
    assert_eq!(
        String::from_utf8_lossy(&done.stdout).trim(),
        "erased patient p-cli: 1 calibrations, 0 sessions, 0 frames"
    );
    assert!(!app.store.patient_exists("p-cli").await.unwrap());
    app.finish().await;
}

both_backends!(
    a_patient_is_erased_everywhere_but_the_audit_log,
    a_live_session_blocks_an_erasure_and_a_racing_start_is_one_or_the_other,
);
