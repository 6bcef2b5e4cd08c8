//! The audit log: every read, stream and refusal audited, append-only on
//! the database, and a read refused when its row cannot be written.
use super::*;

async fn reads_streams_and_refusals_are_audited(b: Backend) {
    let pki = Pki::new();
    let Some(app) = token_app(b, &pki).await else {
        return;
    };
    let token = pki.token("clinic-a", ALL_SCOPES, 300);
    let mut c = client(&app, &pki.credentials(Some(token), None)).await;
    let s = stream_session(&mut c, "p-aud", "walk").await.unwrap();
    c.get_session(pb::GetSessionRequest {
        session_id: s.session_id.clone(),
    })
    .await
    .unwrap();
    let refused =
        get_session_with(&app, &pki, Some(pki.token("clinic-a", "gaitq.stream", 300))).await;
    assert_eq!(refused.code(), Code::PermissionDenied);
    let events = c
        .list_audit_events(pb::ListAuditEventsRequest {
            patient_id: "p-aud".into(),
            ..Default::default()
        })
        .await
        .unwrap()
        .into_inner()
        .events;
    // Newest first: the read, the session's close and open, the calibration.
    let summary: Vec<(&str, &str, i32)> = events
        .iter()
        .map(|e| (e.rpc.as_str(), e.action.as_str(), e.outcome))
        .collect();
    assert_eq!(
        summary,
        [
            ("GetSession", "read", 0),
            ("ComputeJointAngles", "update", 0),
            ("ComputeJointAngles", "create", 0),
            ("Calibrate", "create", 0),
        ]
    );
    assert!(
        events
            .iter()
            .all(|e| e.actor_kind == "token" && e.actor_id == "user-1")
    );
    assert!(
        events[1].reason.contains("200 frames accepted"),
        "{}",
        events[1].reason
    );
    assert_eq!(events[0].session_id, s.session_id);
    assert_eq!(events[3].calibration_id, s.calibration_id);
    assert!(
        events
            .iter()
            .all(|e| e.client_addr.starts_with("127.0.0.1:"))
    );
    // The refusal has no patient but is in the clinic's log.
    let all = c
        .list_audit_events(pb::ListAuditEventsRequest::default())
        .await
        .unwrap()
        .into_inner()
        .events;
    assert!(all.iter().any(|e| e.rpc == "GetSession"
        && e.outcome == Code::PermissionDenied as i32
        && e.reason == "MISSING_SCOPE"));
    app.finish().await;
}

/// The audit table refuses UPDATE and DELETE, on the database itself.
async fn the_audit_log_is_append_only(b: Backend) {
    let file = std::env::temp_dir().join(format!("gaitq-audit-{}.db", uuid::Uuid::new_v4()));
    let Some((url, pg)) = fresh_database(b, &format!("sqlite://{}", file.display())).await else {
        return;
    };
    let store = gaitq::storage::Store::connect(&gaitq::storage::DatabaseUrl::new(url.clone()))
        .await
        .unwrap();
    store.migrate().await.unwrap();
    let event = gaitq::storage::AuditEvent {
        tenant_id: "clinic-a".into(),
        event_id: "e1".into(),
        recorded_at_us: 1,
        actor_kind: gaitq::model::ActorKind::Token,
        actor_id: "u".into(),
        client_addr: "127.0.0.1:1".into(),
        rpc: "GetSession".into(),
        action: gaitq::storage::Action::Read,
        patient_id: "p".into(),
        session_id: "s".into(),
        calibration_id: String::new(),
        outcome: 0,
        reason: String::new(),
    };
    store.append_audit(&event).await.unwrap();
    store.close().await;
    let raw = sqlx::AnyPool::connect(&url).await.unwrap();
    for sql in [
        "UPDATE audit_events SET outcome = 7",
        "DELETE FROM audit_events",
    ] {
        let e = sqlx::query(sqlx::AssertSqlSafe(sql))
            .execute(&raw)
            .await
            .unwrap_err();
        assert!(e.to_string().contains("append-only"), "{sql}: {e}");
    }
    let n: i64 = sqlx::Row::get(
        &sqlx::query("SELECT COUNT(*) FROM audit_events")
            .fetch_one(&raw)
            .await
            .unwrap(),
        0,
    );
    assert_eq!(n, 1);
    raw.close().await;
    if let Some((base, name)) = pg {
        drop_database(&base, &name).await;
    }
}

/// A read whose audit row cannot be written is not answered.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_read_fails_when_its_audit_row_cannot_be_written() {
    let pki = Pki::new();
    let Some(app) = token_app(Backend::Postgres, &pki).await else {
        return;
    };
    let token = pki.token("clinic-a", ALL_SCOPES, 300);
    let mut c = client(&app, &pki.credentials(Some(token), None)).await;
    let s = stream_session(&mut c, "p-closed", "walk").await.unwrap();
    let read = |c: &mut GaitClient| {
        let mut c = c.clone();
        let id = s.session_id.clone();
        async move {
            c.get_session(pb::GetSessionRequest { session_id: id })
                .await
        }
    };
    assert!(read(&mut c).await.is_ok());
    // The audit table goes away under the server.
    let raw = sqlx::AnyPool::connect(&app.postgres_url().unwrap())
        .await
        .unwrap();
    sqlx::query("ALTER TABLE audit_events RENAME TO audit_events_away")
        .execute(&raw)
        .await
        .unwrap();
    let e = read(&mut c).await.unwrap_err();
    assert_eq!(e.code(), Code::Unavailable);
    assert_eq!(
        Reason::of(&e).map(Reason::as_str),
        Some("AUDIT_UNAVAILABLE")
    );
    assert!(!e.message().contains("p-closed"));
    sqlx::query("ALTER TABLE audit_events_away RENAME TO audit_events")
        .execute(&raw)
        .await
        .unwrap();
    raw.close().await;
    assert!(
        read(&mut c).await.is_ok(),
        "answered again once the log is back"
    );
    app.finish().await;
}

both_backends!(
    reads_streams_and_refusals_are_audited,
    the_audit_log_is_append_only,
);
