//! Calibrate: stored and read back, refused with the sensor named, and
//! versions under concurrency.
use super::*;

async fn calibration_is_stored_and_read_back(b: Backend) {
    let Some(app) = spawn_app(b).await else {
        return;
    };
    let rec = fixture(FIXTURE);
    let first = calibrate_on(&app, "p-001", &rec).await;
    assert_eq!(first.version, 1);
    assert_eq!(first.patient_id, "p-001");
    assert_eq!(first.method, pb::CalibrationMethod::NPose as i32);
    assert_eq!(first.window_frames, 120);
    assert_eq!(first.quality.len(), 7);
    assert!(
        first
            .quality
            .iter()
            .all(|q| q.stillness_deg < 1e-3 && q.samples == 120)
    );
    assert_eq!(first.sensor_to_segment.len(), 7);
    assert_eq!(first.pelvis_forward_axis, "+z");
    // The same as the offline calibration.
    let (offline, _) = solve_recording(
        &rec,
        Window::FirstSeconds(2.0),
        &CalibrationOptions::default(),
    )
    .unwrap();
    assert!((first.heading_deg - offline.heading_rad.to_degrees()).abs() < 1e-4);
    let second = calibrate_on(&app, "p-001", &rec).await;
    let third = calibrate_on(&app, "p-001", &rec).await;
    assert_eq!((second.version, third.version), (2, 3));
    let other = calibrate_on(&app, "p-002", &rec).await;
    assert_eq!(other.version, 1, "versions count per patient");

    let mut client = app.client.clone();
    let got = client
        .get_calibration(pb::GetCalibrationRequest {
            calibration_id: first.calibration_id.clone(),
        })
        .await
        .unwrap()
        .into_inner();
    assert_eq!(got, first);

    let page = |token: String| pb::ListCalibrationsRequest {
        patient_id: "p-001".into(),
        page_size: 2,
        page_token: token,
    };
    let p1 = client
        .list_calibrations(page(String::new()))
        .await
        .unwrap()
        .into_inner();
    assert_eq!(
        p1.calibrations
            .iter()
            .map(|c| c.version)
            .collect::<Vec<_>>(),
        [3, 2]
    );
    assert!(!p1.next_page_token.is_empty());
    let p2 = client
        .list_calibrations(page(p1.next_page_token))
        .await
        .unwrap()
        .into_inner();
    assert_eq!(
        p2.calibrations
            .iter()
            .map(|c| c.version)
            .collect::<Vec<_>>(),
        [1]
    );
    assert!(p2.next_page_token.is_empty());

    let e = client
        .get_calibration(pb::GetCalibrationRequest {
            calibration_id: "nope".into(),
        })
        .await
        .unwrap_err();
    assert_eq!(e.code(), Code::NotFound);
    assert!(
        e.message().starts_with("calibration_id:"),
        "{}",
        e.message()
    );
    let e = client
        .list_calibrations(pb::ListCalibrationsRequest {
            patient_id: "p-001".into(),
            page_size: 2,
            page_token: "garbage".into(),
        })
        .await
        .unwrap_err();
    assert_eq!(e.code(), Code::InvalidArgument);
    assert!(e.message().starts_with("page_token:"));
    app.finish().await;
}

async fn a_failed_calibration_names_the_sensor_and_stores_nothing(b: Backend) {
    let Some(app) = spawn_app(b).await else {
        return;
    };
    let rec = fixture(FIXTURE);
    // Four seconds: the last two are walking.
    let reqs = calibrate_requests("p-moved", imu_frames(&rec, rec.window(0.0, 4.0)), 100);
    let e = app
        .client
        .clone()
        .calibrate(tokio_stream::iter(reqs))
        .await
        .unwrap_err();
    assert_eq!(e.code(), Code::FailedPrecondition);
    assert!(
        e.message()
            .starts_with("frames.pelvis: sensor pelvis moved")
            || e.message().contains("moved"),
        "{}",
        e.message()
    );
    assert!(
        e.message().contains("more than the stillness limit of 3°"),
        "{}",
        e.message()
    );
    assert!(
        !app.store.patient_exists("p-moved").await.unwrap(),
        "nothing stored"
    );
    // A vertical forward axis.
    let mut reqs = calibrate_requests("p-axis", imu_frames(&rec, rec.window(0.0, 2.0)), 100);
    if let Some(pb::calibrate_request::Msg::Start(s)) = &mut reqs[0].msg {
        s.pelvis_forward_axis = "sideways".into();
    }
    let e = app
        .client
        .clone()
        .calibrate(tokio_stream::iter(reqs))
        .await
        .unwrap_err();
    assert_eq!(e.code(), Code::InvalidArgument);
    assert!(
        e.message().starts_with("start.pelvis_forward_axis:"),
        "{}",
        e.message()
    );
    app.finish().await;
}

async fn concurrent_calibrations_get_distinct_versions(b: Backend) {
    let Some(app) = spawn_app(b).await else {
        return;
    };
    let rec = fixture(FIXTURE);
    let mut tasks = Vec::new();
    for _ in 0..6 {
        let client = app.client.clone();
        let reqs = calibrate_requests("p-race", imu_frames(&rec, rec.window(0.0, 2.0)), 40);
        tasks.push(tokio::spawn(async move {
            client.clone().calibrate(tokio_stream::iter(reqs)).await
        }));
    }
    let mut versions = Vec::new();
    for t in tasks {
        versions.push(
            t.await
                .unwrap()
                .unwrap()
                .into_inner()
                .calibration
                .unwrap()
                .version,
        );
    }
    versions.sort();
    assert_eq!(versions, [1, 2, 3, 4, 5, 6]);
    app.finish().await;
}

both_backends!(
    concurrent_calibrations_get_distinct_versions,
    calibration_is_stored_and_read_back,
    a_failed_calibration_names_the_sensor_and_stores_nothing,
);
