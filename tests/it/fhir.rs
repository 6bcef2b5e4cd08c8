//! The FHIR export: a simulated walk's and a knee exercise's Bundles,
//! served and offline, against the simulator's known angles; the codes,
//! body sites, identifiers and requests; a live, an interrupted, a missing
//! session. Every Bundle the tests make is also written to
//! `target/tmp/fhir-bundles/`, where `.ci/run` validates it against the
//! official FHIR R4 JSON schema.

use crate::process::{command, gaitq, tmp};
use common::app::{Backend, TestApp, spawn_app, until_interrupted};
use common::proxy::Proxy;
use common::wire::{calibrate_on, frames_request, imu_frames, next_batch, open_stream_on};
use gaitq::fhir::resources::{Bundle, Observation, Resource};
use gaitq::fhir::{IDENTIFIER_SYSTEM, LOINC, uuid_of};
use gaitq::grpc::api::Reason;
use gaitq::grpc::client::requests;
use gaitq::grpc::pb;
use gaitq::kinematics::{AngleKind, Joint};
use gaitq::sim::{Motion, RomDraw, SimOptions, simulate};
use std::path::Path;
use tonic::Code;

/// The knee's active range-of-motion codes, right and left (flexion,
/// extension): only a range-of-motion exercise carries them.
const AROM: [&str; 4] = ["41347-6", "41343-5", "41349-2", "41345-0"];

/// Parses a Bundle and checks it survives serde both ways unchanged.
fn parse(json: &[u8]) -> Bundle {
    let raw: serde_json::Value = serde_json::from_slice(json).unwrap();
    let bundle: Bundle = serde_json::from_slice(json).unwrap();
    assert_eq!(serde_json::to_value(&bundle).unwrap(), raw, "round trip");
    bundle
}

/// Keeps a Bundle for the schema check of `.ci/run`.
fn keep(name: &str, json: &[u8]) {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("fhir-bundles");
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join(format!("{name}.json")), json).unwrap();
}

fn observations(b: &Bundle) -> Vec<&Observation> {
    b.entry
        .iter()
        .filter_map(|e| match &e.resource {
            Resource::Observation(o) => Some(o.as_ref()),
            _ => None,
        })
        .collect()
}

/// An Observation's `<figure>/<side>` (its identifier without the session).
fn key(o: &Observation) -> String {
    o.identifier[0].value.split_once('/').unwrap().1.to_owned()
}

fn find<'a>(b: &'a Bundle, key_: &str) -> &'a Observation {
    observations(b)
        .into_iter()
        .find(|o| key(o) == key_)
        .unwrap_or_else(|| panic!("no Observation {key_}"))
}

fn value(o: &Observation) -> f64 {
    o.value_quantity
        .as_ref()
        .unwrap_or_else(|| panic!("{}: no value", key(o)))
        .value
}

fn loinc(o: &Observation) -> Vec<&str> {
    o.code
        .coding
        .iter()
        .filter(|c| c.system == LOINC)
        .map(|c| c.code.as_str())
        .collect()
}

/// Runs the binary to success; its stderr.
fn run(args: &[&str]) -> String {
    let out = gaitq(args);
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(out.status.success(), "gaitq {args:?}: {err}");
    err
}

/// `gaitq replay` of `rec` for `patient`; the stored session's id.
async fn replay(app: &TestApp, rec: &Path, patient: &str, exercise: Option<&str>) -> String {
    let server = format!("http://{}", app.addr);
    let (rec, patient_, exercise) = (
        rec.to_owned(),
        patient.to_owned(),
        exercise.map(str::to_owned),
    );
    let out = tokio::task::spawn_blocking(move || {
        let mut c = command();
        c.args(["replay", "--server", &server, "--patient", &patient_])
            .args(["--npose-seconds", "2"])
            .arg(&rec);
        if let Some(e) = exercise {
            c.args(["--exercise", &e]);
        }
        c.output().unwrap()
    })
    .await
    .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let sessions = app
        .client
        .clone()
        .list_sessions(pb::ListSessionsRequest {
            patient_id: patient.into(),
            ..Default::default()
        })
        .await
        .unwrap()
        .into_inner()
        .sessions;
    sessions[0].session_id.clone()
}

/// `gaitq export fhir --server … --session …` with `extra` arguments.
async fn served(app: &TestApp, session: &str, name: &str, extra: &[&str]) -> Vec<u8> {
    let out = tmp(&format!("{name}.json"));
    let mut args: Vec<String> = ["export", "fhir", "--server"]
        .map(String::from)
        .into_iter()
        .chain([
            format!("http://{}", app.addr),
            "--session".into(),
            session.into(),
        ])
        .chain(["-o".into(), out.to_str().unwrap().into()])
        .collect();
    args.extend(extra.iter().map(|s| s.to_string()));
    tokio::task::spawn_blocking(move || {
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        run(&args);
        std::fs::read(out).unwrap()
    })
    .await
    .unwrap()
}

/// A walk: the served Bundle carries the simulator's ranges of motion per
/// joint, angle and side (to 0.1°) under gaitq's codes with each side's
/// body site, no active-range-of-motion LOINC code, and the same
/// Observations (to 0.01°) as the offline export of the same recording.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_walks_bundle_carries_its_ranges_and_matches_the_offline_export() {
    let Some(app) = spawn_app(Backend::Sqlite).await else {
        return;
    };
    let (rec, truth) = (tmp("fhir-walk.csv"), tmp("fhir-walk-truth.csv"));
    let (r, t) = (rec.to_str().unwrap(), truth.to_str().unwrap());
    run(&[
        "simulate",
        "--duration",
        "30",
        "--seed",
        "3",
        "-o",
        r,
        "--truth",
        t,
    ]);
    let session = replay(&app, &rec, "p-fhir-walk", None).await;
    let json = served(&app, &session, "fhir-walk-served", &["--curves"]).await;
    keep("walk-served-transaction-curves", &json);
    let b = parse(&json);
    assert_eq!(b.kind, "transaction");
    let truth = gaitq::formats::read_angles(&truth).unwrap();
    for joint in Joint::ALL {
        for angle in AngleKind::ALL {
            let column = truth.column(joint, angle);
            let (lo, hi) = column
                .iter()
                .flatten()
                .fold((f64::MAX, f64::MIN), |(a, b), &v| (a.min(v), b.max(v)));
            let name = joint.kind.angle_names()[angle.index()].replace('_', "-");
            let o = find(
                &b,
                &format!("{}-{name}-range/{}", joint.kind.name(), joint.side.name()),
            );
            assert!(
                (value(o) - (hi - lo)).abs() < 0.1,
                "{joint:?} {angle:?}: {} against the simulator's {:.3}",
                value(o),
                hi - lo
            );
            assert_eq!(o.status, "final");
            let site = &o.body_site.as_ref().unwrap().coding[0].code;
            let expected = match (joint.kind.name(), joint.side.name()) {
                ("knee", "right") => "6757004",
                ("knee", "left") => "82169009",
                ("hip", "right") => "287579007",
                ("hip", "left") => "287679003",
                ("ankle", "right") => "6685009",
                _ => "51636004",
            };
            assert_eq!(site, expected, "{joint:?}");
        }
    }
    for o in observations(&b) {
        assert!(
            loinc(o).iter().all(|c| !AROM.contains(c)),
            "a walk's {} carries an active range-of-motion code",
            key(o)
        );
        assert_eq!(o.code.coding[0].system, "urn:gaitq:figure");
    }
    // The walk's figures are there, and its curves at the stream's rate.
    assert!(
        (find(&b, "cadence/both")
            .value_quantity
            .as_ref()
            .unwrap()
            .value)
            > 60.0
    );
    let curves = find(&b, "knee-angle-curves/left");
    let sampled = curves.component[0].value_sampled_data.as_ref().unwrap();
    assert!(
        (sampled.period - 1000.0 / 60.0).abs() < 0.01,
        "{}",
        sampled.period
    );
    assert_eq!(sampled.data.split(' ').count(), 30 * 60);

    // Offline, through the same mapping: the same Observations.
    let out = tmp("fhir-walk-offline.json");
    run(&[
        "export",
        "fhir",
        r,
        "--patient",
        "p-fhir-walk",
        "--curves",
        "-o",
        out.to_str().unwrap(),
    ]);
    let offline_json = std::fs::read(&out).unwrap();
    keep("walk-offline-transaction-curves", &offline_json);
    let offline = parse(&offline_json);
    let (a, o) = (observations(&b), observations(&offline));
    assert_eq!(a.len(), o.len());
    for (a, o) in a.iter().zip(&o) {
        assert_eq!(
            (key(a), &a.code, &a.body_site),
            (key(o), &o.code, &o.body_site)
        );
        assert_eq!(a.value_integer, o.value_integer, "{}", key(a));
        assert_eq!(
            a.data_absent_reason.is_some(),
            o.data_absent_reason.is_some()
        );
        if let (Some(x), Some(y)) = (&a.value_quantity, &o.value_quantity) {
            assert!(
                (x.value - y.value).abs() <= 0.0100001,
                "{}: {} against {}",
                key(a),
                x.value,
                y.value
            );
            assert_eq!(x.code, y.code);
        }
    }
    app.finish().await;
}

/// A knee range-of-motion exercise: each side's highest peak under LOINC's
/// active knee flexion (41347-6 right, 41343-5 left), its best extension
/// under 41349-2 / 41345-0, as the summary has them and within a degree of
/// the simulator's drawn repetitions; every transaction entry a
/// conditional create on the resource's own identifier.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_knee_exercise_carries_loinc_active_range_of_motion_per_side() {
    let Some(app) = spawn_app(Backend::Sqlite).await else {
        return;
    };
    let (rec, truth) = (tmp("fhir-rom.csv"), tmp("fhir-rom-truth.csv"));
    let (r, t) = (rec.to_str().unwrap(), truth.to_str().unwrap());
    run(&[
        "simulate",
        "--motion",
        "knee-rom",
        "--duration",
        "35",
        "-o",
        r,
        "--truth",
        t,
    ]);
    let session = replay(&app, &rec, "p-fhir-rom", Some("knee_flexion_rom")).await;
    let json = served(&app, &session, "fhir-rom", &[]).await;
    keep("knee-rom-served-transaction", &json);
    let b = parse(&json);
    let draw = RomDraw::default();
    for (k, side, flexion_code, extension_code) in [
        (0, "left", "41343-5", "41345-0"),
        (1, "right", "41347-6", "41349-2"),
    ] {
        let drawn: Vec<(f64, f64)> = (0..4).map(|i| draw.repetition(k, i)).collect();
        let best_peak = drawn.iter().map(|d| d.0).fold(f64::MIN, f64::max);
        let best_extension = drawn.iter().map(|d| d.1).fold(f64::MAX, f64::min);
        let f = find(&b, &format!("knee-flexion-rom/{side}"));
        assert_eq!(loinc(f), [flexion_code], "{side}");
        assert!(
            (value(f) - best_peak).abs() < 1.0,
            "{side}: {} against {best_peak:.2}",
            value(f)
        );
        let x = find(&b, &format!("knee-extension-rom/{side}"));
        assert_eq!(loinc(x), [extension_code], "{side}");
        // Extension past neutral: the least flexion, negated.
        assert!(
            (value(x) + best_extension).abs() < 1.0,
            "{side}: {} against {:.2}",
            value(x),
            -best_extension
        );
        assert_eq!(
            f.component
                .iter()
                .find(|c| c.code.coding[0].code == "rom-repetitions")
                .unwrap()
                .value_integer,
            Some(4)
        );
    }
    // Only those four Observations carry a LOINC code.
    let coded: usize = observations(&b)
        .iter()
        .filter(|o| !loinc(o).is_empty())
        .count();
    assert_eq!(coded, 4);
    // Idempotent: every entry a conditional create on its identifier (the
    // Provenance's, which R4 lacks, is its tag), under that identifier's
    // version-5 UUID.
    let mut urls = std::collections::HashSet::new();
    for e in &b.entry {
        let r = e
            .request
            .as_ref()
            .expect("a transaction entry has a request");
        let (search, value) = match &e.resource {
            Resource::Observation(o) => ("identifier", o.identifier[0].value.clone()),
            Resource::Device(d) => ("identifier", d.identifier[0].value.clone()),
            Resource::Provenance(p) => ("_tag", p.meta.tag[0].code.clone()),
        };
        let kind = serde_json::to_value(&e.resource).unwrap()["resourceType"].clone();
        assert_eq!(
            (r.method.as_str(), serde_json::Value::from(r.url.as_str())),
            ("POST", kind)
        );
        assert_eq!(
            r.if_none_exist,
            format!("{search}={IDENTIFIER_SYSTEM}|{value}")
        );
        assert_eq!(e.full_url, format!("urn:uuid:{}", uuid_of(&value)));
        assert!(urls.insert(e.full_url.clone()), "{} twice", e.full_url);
    }
    // The same session exported again: the same identifiers and URLs.
    let again = parse(&served(&app, &session, "fhir-rom-2", &[]).await);
    let ids = |b: &Bundle| {
        b.entry
            .iter()
            .map(|e| e.full_url.clone())
            .collect::<Vec<_>>()
    };
    assert_eq!(ids(&again), ids(&b));
    let collection = served(&app, &session, "fhir-rom-c", &["--bundle", "collection"]).await;
    keep("knee-rom-served-collection", &collection);
    let c = parse(&collection);
    assert_eq!(c.kind, "collection");
    assert!(c.entry.iter().all(|e| e.request.is_none()));
    app.finish().await;
}

/// A live session is FAILED_PRECONDITION; once the stream breaks it is
/// interrupted and exported as `preliminary`; a missing session is
/// NOT_FOUND, a bad bundle type INVALID_ARGUMENT; every call is audited.
async fn only_an_ended_session_is_exported(backend: Backend) {
    let Some(app) = spawn_app(backend).await else {
        return;
    };
    let opt = SimOptions {
        motion: Motion::Gait,
        duration_s: 6.0,
        ..SimOptions::default()
    };
    let rec = simulate(&opt).recording;
    calibrate_on(&app, "p-fhir-live", &rec).await;
    let start = requests::session_start("p-fhir-live", "walk", None);
    let proxy = Proxy::start(app.addr).await;
    let (tx, mut stream) = open_stream_on(proxy.client().await, start).await;
    tx.send(frames_request(imu_frames(&rec, 0..200)))
        .await
        .unwrap();
    let session_id = next_batch(&mut stream).await.session_id;
    let export = |session_id: String, bundle_type: i32| {
        let mut client = app.client.clone();
        async move {
            client
                .export_session_fhir(pb::ExportSessionFhirRequest {
                    session_id,
                    bundle_type,
                    curves: false,
                })
                .await
        }
    };
    let live = export(session_id.clone(), 0).await.unwrap_err();
    assert_eq!(live.code(), Code::FailedPrecondition, "{live:?}");
    assert_eq!(Reason::of(&live), Some(Reason::SessionStillOpen));
    // The connection cut (a closed request stream would complete it).
    proxy.cut();
    drop((tx, stream));
    until_interrupted(&app.store, &session_id).await;
    let answer = export(session_id.clone(), pb::FhirBundleType::Collection as i32)
        .await
        .unwrap()
        .into_inner();
    keep(&format!("interrupted-collection-{backend:?}"), &answer.json);
    let b = parse(&answer.json);
    let obs = observations(&b);
    assert_eq!(answer.observations as usize, obs.len());
    assert!(obs.iter().all(|o| o.status == "preliminary"));
    let missing = export(uuid::Uuid::new_v4().to_string(), 0)
        .await
        .unwrap_err();
    assert_eq!(
        (missing.code(), Reason::of(&missing)),
        (Code::NotFound, Some(Reason::SessionNotFound))
    );
    let bad = export(session_id.clone(), 7).await.unwrap_err();
    assert_eq!(bad.code(), Code::InvalidArgument);
    let rows = app
        .store
        .list_audit(&Default::default(), 100, None)
        .await
        .unwrap();
    let calls: Vec<i32> = rows
        .iter()
        .filter(|r| r.rpc == "ExportSessionFhir")
        .map(|r| r.outcome)
        .collect();
    assert_eq!(
        calls,
        [
            Code::InvalidArgument,
            Code::NotFound,
            Code::Ok,
            Code::FailedPrecondition
        ]
        .map(|c| c as i32),
        "newest first"
    );
    app.finish().await;
}

common::both_backends!(only_an_ended_session_is_exported);

/// The real Xsens trial, an export folder, offline: a Bundle (checked by
/// the schema step), under the same identifiers each time.
#[test]
fn a_recording_folder_exports_offline_under_the_same_ids_each_time() {
    let trial = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/xsens-mtw-walking");
    let export = |name: &str| {
        let out = tmp(name);
        let args = [
            "export",
            "fhir",
            trial.to_str().unwrap(),
            "--patient",
            "p-trial",
        ];
        run(&[
            &args[..],
            &["--npose-seconds", "1", "-o", out.to_str().unwrap()],
        ]
        .concat());
        std::fs::read(out).unwrap()
    };
    let (first, second) = (export("trial-1.json"), export("trial-2.json"));
    keep("xsens-trial-offline-transaction", &first);
    let urls = |b: &Bundle| {
        b.entry
            .iter()
            .map(|e| e.full_url.clone())
            .collect::<Vec<_>>()
    };
    assert_eq!(urls(&parse(&first)), urls(&parse(&second)));
    assert!(!observations(&parse(&first)).is_empty());
}
