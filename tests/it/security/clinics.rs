//! Clinics and scopes: another clinic's ids are not found, a read-only
//! token cannot stream.
use super::*;

async fn another_clinics_ids_are_not_found_like_missing_ones(b: Backend) {
    let pki = Pki::new();
    let Some(app) = token_app(b, &pki).await else {
        return;
    };
    let token_a = pki.token("clinic-a", ALL_SCOPES, 300);
    let token_b = pki.token("clinic-b", ALL_SCOPES, 300);
    let mut b_client = client(&app, &pki.credentials(Some(token_b), None)).await;
    let s = stream_session(&mut b_client, "p-of-b", "walk")
        .await
        .unwrap();
    let mut a = client(&app, &pki.credentials(Some(token_a), None)).await;
    let foreign = a
        .get_session(pb::GetSessionRequest {
            session_id: s.session_id.clone(),
        })
        .await
        .unwrap_err();
    let missing = a
        .get_session(pb::GetSessionRequest {
            session_id: uuid::Uuid::new_v4().to_string(),
        })
        .await
        .unwrap_err();
    assert_eq!(foreign.code(), Code::NotFound);
    assert_eq!(
        (foreign.message(), foreign.details()),
        (missing.message(), missing.details()),
        "the same answer, byte for byte"
    );
    // The same for the frames, the calibration and the patient.
    let angles = a
        .get_session_angles(pb::GetSessionAnglesRequest {
            session_id: s.session_id.clone(),
        })
        .await
        .unwrap_err();
    assert_eq!(
        (angles.code(), angles.message()),
        (missing.code(), missing.message())
    );
    let cal_foreign = a
        .get_calibration(pb::GetCalibrationRequest {
            calibration_id: s.calibration_id.clone(),
        })
        .await
        .unwrap_err();
    let cal_missing = a
        .get_calibration(pb::GetCalibrationRequest {
            calibration_id: "c-none".into(),
        })
        .await
        .unwrap_err();
    assert_eq!(
        (
            cal_foreign.code(),
            cal_foreign.message(),
            cal_foreign.details()
        ),
        (
            cal_missing.code(),
            cal_missing.message(),
            cal_missing.details()
        )
    );
    // Watching it, too (a session of another clinic, live or not).
    let watch = |id: &str| pb::WatchSessionRequest {
        session_id: id.to_owned(),
        ..Default::default()
    };
    let w_foreign = a.watch_session(watch(&s.session_id)).await.unwrap_err();
    let w_missing = a
        .watch_session(watch(&uuid::Uuid::new_v4().to_string()))
        .await
        .unwrap_err();
    assert_eq!(
        (w_foreign.code(), w_foreign.message(), w_foreign.details()),
        (missing.code(), missing.message(), missing.details()),
        "the same answer, byte for byte"
    );
    assert_eq!(
        (w_missing.message(), w_missing.details()),
        (missing.message(), missing.details())
    );
    let list = |patient: &str| pb::ListSessionsRequest {
        patient_id: patient.into(),
        ..Default::default()
    };
    let p_foreign = a.list_sessions(list("p-of-b")).await.unwrap_err();
    let p_missing = a.list_sessions(list("p-nobody")).await.unwrap_err();
    assert_eq!(
        (p_foreign.code(), p_foreign.message(), p_foreign.details()),
        (p_missing.code(), p_missing.message(), p_missing.details())
    );
    // And a patient's progress.
    let progress = |patient: &str| pb::GetPatientProgressRequest {
        patient_id: patient.into(),
        ..Default::default()
    };
    let (g_foreign, g_missing) = {
        let _one_at_a_time = crate::progress::CALLS.lock().await;
        (
            a.get_patient_progress(progress("p-of-b"))
                .await
                .unwrap_err(),
            a.get_patient_progress(progress("p-nobody"))
                .await
                .unwrap_err(),
        )
    };
    assert_eq!(g_foreign.code(), Code::NotFound);
    assert_eq!(
        (g_foreign.message(), g_foreign.details()),
        (g_missing.message(), g_missing.details())
    );
    // And its FHIR export.
    let export = |id: String| pb::ExportSessionFhirRequest {
        session_id: id,
        ..Default::default()
    };
    let x_foreign = a
        .export_session_fhir(export(s.session_id.clone()))
        .await
        .unwrap_err();
    assert_eq!(
        (x_foreign.code(), x_foreign.message(), x_foreign.details()),
        (missing.code(), missing.message(), missing.details()),
        "the same answer, byte for byte"
    );
    // Its own clinic's token without gaitq.read is refused.
    let stream_only = pki.token("clinic-b", "gaitq.stream", 300);
    let denied = client(&app, &pki.credentials(Some(stream_only), None))
        .await
        .export_session_fhir(export(s.session_id.clone()))
        .await
        .unwrap_err();
    assert_eq!(denied.code(), Code::PermissionDenied);
    // B still sees its own.
    let own = b_client
        .get_session(pb::GetSessionRequest {
            session_id: s.session_id.clone(),
        })
        .await
        .unwrap()
        .into_inner();
    assert_eq!(own.frames_accepted, 200);
    app.finish().await;
}

/// ListPatients: a clinic's own patients in id order, a page at a time,
/// without one being erased or another clinic's.
async fn a_clinic_lists_its_own_patients_a_page_at_a_time(b: Backend) {
    let pki = Pki::new();
    let Some(app) = token_app(b, &pki).await else {
        return;
    };
    let token =
        |clinic: &str, scope: &str| pki.credentials(Some(pki.token(clinic, scope, 300)), None);
    let mut a = client(&app, &token("clinic-a", ALL_SCOPES)).await;
    let mut b_client = client(&app, &token("clinic-b", ALL_SCOPES)).await;
    for p in ["p-3", "p-1", "p-5", "p-2", "p-4"] {
        a.register_patient(pb::RegisterPatientRequest {
            patient_id: p.into(),
        })
        .await
        .unwrap();
    }
    b_client
        .register_patient(pb::RegisterPatientRequest {
            patient_id: "p-b".into(),
        })
        .await
        .unwrap();
    client(&app, &token("clinic-a", "gaitq.patients.erase"))
        .await
        .erase_patient(pb::ErasePatientRequest {
            patient_id: "p-3".into(),
        })
        .await
        .unwrap();
    let mut pages = Vec::new();
    let mut page_token = String::new();
    loop {
        let r = a
            .list_patients(pb::ListPatientsRequest {
                page_size: 2,
                page_token,
            })
            .await
            .unwrap()
            .into_inner();
        pages.push(
            r.patients
                .iter()
                .map(|p| p.patient_id.clone())
                .collect::<Vec<_>>(),
        );
        if r.next_page_token.is_empty() {
            break;
        }
        page_token = r.next_page_token;
    }
    assert_eq!(pages, [vec!["p-1", "p-2"], vec!["p-4", "p-5"]]);
    let all = gaitq::grpc::client::list_patients(&https(&app), &token("clinic-b", "gaitq.read"))
        .await
        .unwrap();
    assert_eq!(all.len(), 1);
    assert_eq!(all[0].0, "p-b");
    let bad = a
        .list_patients(pb::ListPatientsRequest {
            page_size: 2,
            page_token: "x".into(),
        })
        .await
        .unwrap_err();
    assert_eq!(bad.code(), Code::InvalidArgument);
    let denied = client(&app, &token("clinic-a", "gaitq.stream"))
        .await
        .list_patients(pb::ListPatientsRequest::default())
        .await
        .unwrap_err();
    assert_eq!(denied.code(), Code::PermissionDenied);
    app.finish().await;
}

async fn a_read_only_token_cannot_stream_and_stores_nothing(b: Backend) {
    let pki = Pki::new();
    let Some(app) = token_app(b, &pki).await else {
        return;
    };
    let reader = pki.token("clinic-a", "gaitq.read", 300);
    let mut c = client(&app, &pki.credentials(Some(reader), None)).await;
    let e = stream_session(&mut c, "p-ro", "walk").await.unwrap_err();
    assert_eq!(e.code(), Code::PermissionDenied);
    assert_eq!(Reason::of(&e).map(Reason::as_str), Some("MISSING_SCOPE"));
    let mut reqs = vec![requests::session_start("p-ro", "walk", None)];
    reqs.push(requests::session_frames(requests::recording_frames(
        &rec(),
        0..10,
    )));
    let e = c
        .compute_joint_angles(tokio_stream::iter(reqs))
        .await
        .unwrap_err();
    assert_eq!(e.code(), Code::PermissionDenied);
    let store = app.store.for_tenant("clinic-a");
    assert!(!store.patient_exists("p-ro").await.unwrap());
    assert!(
        store
            .list_sessions("p-ro", 10, None)
            .await
            .unwrap()
            .is_empty()
    );
    // Only the two refusals are in the log.
    let rows = store
        .list_audit(&Default::default(), 10, None)
        .await
        .unwrap();
    assert_eq!(rows.len(), 2, "{rows:?}");
    assert!(
        rows.iter()
            .all(|r| r.outcome == Code::PermissionDenied as i32)
    );
    assert_eq!(
        rows.iter().map(|r| r.rpc.as_str()).collect::<Vec<_>>(),
        ["ComputeJointAngles", "Calibrate"]
    );
    app.finish().await;
}

both_backends!(
    another_clinics_ids_are_not_found_like_missing_ones,
    a_read_only_token_cannot_stream_and_stores_nothing,
    a_clinic_lists_its_own_patients_a_page_at_a_time,
);
