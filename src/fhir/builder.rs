//! The Bundle, resource by resource.

use super::datatypes::{body_site, category, reference, values};
use super::figures::{self, Figure, Results};
use super::resources::*;
use super::{BundleKind, IDENTIFIER_SYSTEM, MissingCode, Options, Session, curves, uuid_of};
use crate::kinematics::{SEGMENTS, Side};
use crate::sys::clock::rfc3339;
use uuid::Uuid;

struct Builder<'a> {
    session: Session<'a>,
    options: Options<'a>,
    entries: Vec<Entry>,
}

impl Builder<'_> {
    /// Adds a resource under its identifier value; its UUID.
    fn add(&mut self, value: String, resource: Resource, kind: &str) -> Uuid {
        let uuid = uuid_of(&value);
        // A Provenance has no identifier in R4: it is found by its tag.
        let search = if matches!(resource, Resource::Provenance(_)) {
            "_tag"
        } else {
            "identifier"
        };
        let request = (self.options.kind == BundleKind::Transaction).then(|| Request {
            method: "POST".into(),
            url: kind.into(),
            if_none_exist: format!("{search}={IDENTIFIER_SYSTEM}|{value}"),
        });
        self.entries.push(Entry {
            full_url: format!("urn:uuid:{uuid}"),
            resource,
            request,
        });
        uuid
    }

    fn identifier(value: &str) -> Vec<Identifier> {
        vec![Identifier {
            system: IDENTIFIER_SYSTEM.into(),
            value: value.into(),
        }]
    }

    fn devices(&mut self) -> (Uuid, Uuid) {
        let s = self.session.session_id;
        let version = env!("CARGO_PKG_VERSION");
        let software = format!("gaitq/{version}");
        let device = |id: &str,
                      name: String,
                      kind: &str,
                      parent: Option<Uuid>,
                      version: Vec<DeviceVersion>| {
            Resource::Device(Box::new(Device {
                identifier: Builder::identifier(id),
                status: "active".into(),
                manufacturer: None,
                device_name: vec![DeviceName {
                    name,
                    kind: "user-friendly-name".into(),
                }],
                kind: CodeableConcept {
                    coding: Vec::new(),
                    text: Some(kind.into()),
                },
                version,
                parent: parent.map(reference),
            }))
        };
        let gaitq = device(
            &software,
            "gaitq".into(),
            "Software computing joint angles from inertial sensors",
            None,
            vec![DeviceVersion {
                value: version.into(),
            }],
        );
        let gaitq = self.add(software.clone(), gaitq, "Device");
        let set_id = format!("{s}/imu-set");
        let set = device(
            &set_id,
            format!("{} IMUs (pelvis, thighs, shanks, feet)", SEGMENTS.len()),
            "Inertial measurement unit set",
            None,
            Vec::new(),
        );
        let set = self.add(set_id, set, "Device");
        for segment in SEGMENTS {
            let id = format!("{s}/imu/{}", segment.name());
            let imu = device(
                &id,
                format!("{} IMU", segment.name().replace('_', " ")),
                "Inertial measurement unit",
                Some(set),
                Vec::new(),
            );
            self.add(id, imu, "Device");
        }
        (gaitq, set)
    }

    fn observation(&self, f: &Figure, set: Uuid) -> Result<Observation, MissingCode> {
        let codes = self.options.codes;
        let concept = |code: &str| {
            codes
                .concept(code, f.side)
                .ok_or_else(|| MissingCode(code.to_owned()))
        };
        let value = values(&f.value);
        let component = f
            .components
            .iter()
            .map(|(code, v)| {
                let v = values(v);
                Ok(Component {
                    code: concept(code)?,
                    value_quantity: v.quantity,
                    value_integer: v.integer,
                    value_sampled_data: v.sampled,
                    data_absent_reason: v.absent,
                })
            })
            .collect::<Result<_, MissingCode>>()?;
        Ok(Observation {
            identifier: Builder::identifier(&self.value_of(&f.code, f.side)),
            status: if self.session.completed {
                "final"
            } else {
                "preliminary"
            }
            .into(),
            category: vec![category(f.category)],
            code: concept(&f.code)?,
            subject: self.subject(),
            effective_period: self.period(),
            issued: rfc3339(self.options.now_us),
            value_quantity: value.quantity,
            value_integer: value.integer,
            value_sampled_data: value.sampled,
            data_absent_reason: value.absent,
            note: f
                .notes
                .iter()
                .map(|t| Annotation { text: t.clone() })
                .collect(),
            body_site: f.side.map(|s| body_site(s, f.joint)),
            device: reference(set),
            component,
        })
    }

    fn value_of(&self, figure: &str, side: Option<Side>) -> String {
        let side = side.map_or("both", Side::name);
        format!("{}/{figure}/{side}", self.session.session_id)
    }

    fn subject(&self) -> Reference {
        Reference {
            identifier: Some(Identifier {
                system: self
                    .options
                    .patient_system
                    .replace("{tenant}", self.session.tenant),
                value: self.session.patient_id.into(),
            }),
            ..Reference::default()
        }
    }

    fn period(&self) -> Option<Period> {
        self.session.period_us.map(|(a, b)| Period {
            start: rfc3339(a),
            end: rfc3339(b),
        })
    }
}

/// The session's Bundle.
pub fn bundle(
    session: Session,
    results: &Results,
    options: Options,
) -> Result<Bundle, MissingCode> {
    let mut b = Builder {
        session,
        options,
        entries: Vec::new(),
    };
    let (gaitq, set) = b.devices();
    let mut targets = Vec::new();
    let curves = options.curves.map_or_else(Vec::new, |angles| {
        curves::curves(
            angles,
            results.figures,
            results.undetermined,
            curves::BUDGET_BYTES,
        )
    });
    let curves = curves.iter().map(curves::JointCurves::figure);
    for f in figures::figures(results).into_iter().chain(curves) {
        let o = b.observation(&f, set)?;
        let value = o.identifier[0].value.clone();
        targets.push(b.add(value, Resource::Observation(Box::new(o)), "Observation"));
    }
    let calibration = Reference {
        reference: None,
        identifier: session.calibration_id.map(|id| Identifier {
            system: format!("urn:gaitq:{}:calibration", session.tenant),
            value: id.into(),
        }),
        display: Some(format!(
            "{} calibration{}",
            session.calibration_method,
            if session.calibration_id.is_none() {
                " computed from the recording"
            } else {
                ""
            }
        )),
    };
    let recorded_session = Reference {
        reference: None,
        identifier: Some(Identifier {
            system: format!("urn:gaitq:{}:session", session.tenant),
            value: session.session_id.into(),
        }),
        display: Some("gaitq session".into()),
    };
    let provenance_id = format!("{}/provenance", session.session_id);
    let provenance = Provenance {
        meta: Meta {
            tag: vec![Coding {
                system: IDENTIFIER_SYSTEM.into(),
                code: provenance_id.clone(),
                display: None,
            }],
        },
        target: targets.into_iter().map(reference).collect(),
        occurred_period: b.period(),
        recorded: rfc3339(options.now_us),
        activity: CodeableConcept {
            coding: Vec::new(),
            text: Some(format!(
                "joint angles from seven IMUs by gaitq {}",
                env!("CARGO_PKG_VERSION")
            )),
        },
        agent: vec![Agent {
            who: reference(gaitq),
        }],
        entity: vec![
            ProvenanceEntity {
                role: "source".into(),
                what: recorded_session,
            },
            ProvenanceEntity {
                role: "source".into(),
                what: calibration,
            },
        ],
    };
    b.add(
        provenance_id,
        Resource::Provenance(Box::new(provenance)),
        "Provenance",
    );
    Ok(Bundle {
        resource_type: "Bundle".into(),
        kind: options.kind.name().into(),
        identifier: Identifier {
            system: IDENTIFIER_SYSTEM.into(),
            value: format!("{}/bundle/{}", session.session_id, options.kind.name()),
        },
        timestamp: rfc3339(options.now_us),
        entry: b.entries,
    })
}

#[cfg(test)]
mod tests {
    use super::super::{CodeMap, DEFAULT_PATIENT_SYSTEM, bundle};
    use super::*;
    use crate::kinematics::gait::{SessionFigures, SideEvents, SideFigures};
    use crate::kinematics::stats::AngleStats;
    use crate::kinematics::{FrameAngles, Joint};
    use crate::model::AngleSeries;

    /// 100 Hz, every joint `[a·sin(2πt), 2, -1]` with `a` 10° for the
    /// hips, 30° the knees, 5° the ankles; a stride a second.
    fn walk(seconds: usize) -> (AngleSeries, SessionFigures) {
        let mut angles = AngleSeries::default();
        for i in 0..seconds * 100 {
            let t = i as f64 / 100.0;
            let s = (std::f64::consts::TAU * t).sin();
            let mut f = FrameAngles::default();
            for j in Joint::ALL {
                let a = [10.0, 30.0, 5.0][j.index() / 2];
                f.joints[j.index()] = Some([a * s, 2.0, -1.0]);
            }
            angles.times.push(t);
            angles.frames.push(f);
        }
        let events = SideEvents {
            initial_contacts: (0..seconds).map(|k| k as f64).collect(),
            toe_offs: (0..seconds).map(|k| k as f64 + 0.6).collect(),
            mid_swings: Vec::new(),
        };
        let side = SideFigures {
            strides: seconds - 1,
            stride_time_mean_s: 1.0,
            stride_time_cv_pct: 0.0,
            stance_fraction: Some(0.6),
            events,
        };
        let figures = SessionFigures::Gait {
            cadence_steps_per_min: 120.0,
            sides: [side.clone(), side],
            rom_symmetry_pct: [[0.0; 3]; 3],
        };
        (angles, figures)
    }

    fn export(
        angles: &AngleSeries,
        figures: &SessionFigures,
        undetermined: [bool; 6],
        completed: bool,
        curves: bool,
    ) -> Bundle {
        let mut stats = AngleStats::default();
        angles.frames.iter().for_each(|f| stats.push(f));
        let codes = CodeMap::default();
        bundle(
            Session {
                tenant: "clinic-a",
                session_id: "s-1",
                patient_id: "p-1",
                completed,
                period_us: Some((1_000_000, 2_000_000)),
                calibration_id: Some("c-1"),
                calibration_method: "walking",
            },
            &Results {
                stats: &stats,
                figures: Some(figures),
                undetermined,
                exercise_mismatch: None,
            },
            Options {
                kind: BundleKind::Collection,
                codes: &codes,
                patient_system: DEFAULT_PATIENT_SYSTEM,
                curves: curves.then_some(angles),
                now_us: 3_000_000,
            },
        )
        .unwrap()
    }

    fn observation<'a>(b: &'a Bundle, value: &str) -> &'a Observation {
        b.entry
            .iter()
            .find_map(|e| match &e.resource {
                Resource::Observation(o) if o.identifier[0].value == value => Some(o.as_ref()),
                _ => None,
            })
            .unwrap_or_else(|| panic!("no {value}"))
    }

    #[test]
    fn figures_carry_hand_computed_values_the_patient_by_identifier() {
        let (angles, figures) = walk(10);
        let b = export(&angles, &figures, [false; 6], true, false);
        let o = observation(&b, "s-1/knee-flexion-range/left");
        // 30·sin over whole periods at 100 Hz reaches ±30 exactly.
        assert_eq!(o.value_quantity.as_ref().unwrap().value, 60.0);
        assert_eq!(o.value_quantity.as_ref().unwrap().code, "deg");
        assert_eq!(o.status, "final");
        let subject = o.subject.identifier.as_ref().unwrap();
        assert_eq!(
            (subject.system.as_str(), subject.value.as_str()),
            ("urn:gaitq:clinic-a:patient", "p-1")
        );
        assert!(o.subject.reference.is_none());
        let stance = observation(&b, "s-1/stance-fraction/right");
        assert_eq!(stance.value_quantity.as_ref().unwrap().value, 60.0);
        assert_eq!(
            stance.body_site.as_ref().unwrap().coding[0].code,
            "62175007"
        );
        let cadence = observation(&b, "s-1/cadence/both");
        assert_eq!(cadence.value_quantity.as_ref().unwrap().code, "/min");
        assert!(cadence.body_site.is_none());
        assert!(!b.entry.iter().any(|e| matches!(&e.resource, Resource::Observation(o) if o.identifier[0].value.contains("curves"))));
        let interrupted = export(&angles, &figures, [false; 6], false, false);
        assert_eq!(
            observation(&interrupted, "s-1/knee-flexion-range/left").status,
            "preliminary"
        );
    }

    #[test]
    fn an_undetermined_joint_has_a_reason_never_a_value() {
        let (angles, figures) = walk(10);
        let mut undetermined = [false; 6];
        let ankle = Joint::ALL[5];
        undetermined[ankle.index()] = true;
        let b = export(&angles, &figures, undetermined, true, true);
        for v in [
            "s-1/ankle-dorsiflexion-range/right",
            "s-1/ankle-dorsiflexion-peak/right",
            "s-1/ankle-inversion-range-symmetry/both",
        ] {
            let o = observation(&b, v);
            assert!(
                o.value_quantity.is_none() && o.value_integer.is_none(),
                "{v}"
            );
            let r = o.data_absent_reason.as_ref().unwrap();
            assert_eq!(r.coding[0].code, "unknown");
            assert!(r.text.as_ref().unwrap().contains("UNDETERMINED"));
        }
        let curves = observation(&b, "s-1/ankle-angle-curves/right");
        assert!(
            curves
                .component
                .iter()
                .all(|c| c.value_sampled_data.is_none() && c.data_absent_reason.is_some())
        );
        // The other side's ankle is given.
        assert!(
            observation(&b, "s-1/ankle-dorsiflexion-range/left")
                .value_quantity
                .is_some()
        );
        assert!(
            observation(&b, "s-1/ankle-angle-curves/left").component[0]
                .value_sampled_data
                .is_some()
        );
    }

    #[test]
    fn an_hour_long_walk_is_cut_to_mean_cycles_under_4_mb() {
        let (angles, figures) = walk(3600);
        let b = export(&angles, &figures, [false; 6], true, true);
        let json = serde_json::to_vec(&b).unwrap();
        assert!(json.len() < 4_000_000, "{} bytes", json.len());
        let o = observation(&b, "s-1/knee-angle-curves/left");
        assert!(
            o.note[0]
                .text
                .contains("mean curves of the side's 3599 gait cycles"),
            "{:?}",
            o.note
        );
        let d = o.component[0].value_sampled_data.as_ref().unwrap();
        assert_eq!(d.period, 10.0);
        let v: Vec<f64> = d.data.split(' ').map(|x| x.parse().unwrap()).collect();
        assert_eq!(v.len(), 101);
        // A quarter into the cycle, 30·sin(π/2).
        assert!((v[25] - 30.0).abs() < 0.01, "{}", v[25]);
        assert!(v[0].abs() < 0.01 && v[50].abs() < 0.01);
    }

    /// The codes the Bundles of a walk (with curves), a knee and a hip
    /// exercise and a count of repetitions use: every one of the built-in map's, and
    /// none besides.
    #[test]
    fn the_built_in_map_has_exactly_the_exported_figures() {
        use crate::kinematics::gait::{RomRepetition, RomSide};
        use crate::kinematics::{JointKind, Side};
        let (angles, walking) = walk(10);
        let rom_side = |side| RomSide {
            side,
            repetitions: vec![RomRepetition {
                peak_at_s: 1.0,
                peak_flexion: 100.0,
                extension: 4.0,
            }],
        };
        let exercise = |kind| SessionFigures::RangeOfMotion {
            kind,
            sides: [Some(rom_side(Side::Left)), Some(rom_side(Side::Right))],
        };
        let (knee, hip) = (exercise(JointKind::Knee), exercise(JointKind::Hip));
        let repetitions = SessionFigures::Repetitions {
            joint: Joint::ALL[2],
            count: 7,
        };
        let mut used = std::collections::BTreeSet::new();
        for (figures, curves) in [
            (&walking, true),
            (&knee, false),
            (&hip, false),
            (&repetitions, false),
        ] {
            let b = export(&angles, figures, [false; 6], true, curves);
            for e in &b.entry {
                if let Resource::Observation(o) = &e.resource {
                    used.insert(o.code.coding[0].code.clone());
                    for c in &o.component {
                        used.insert(c.code.coding[0].code.clone());
                    }
                }
            }
            if figures == &knee {
                let x = observation(&b, "s-1/knee-extension-rom/left");
                // 4° short of straight is -4° of extension.
                assert_eq!(x.value_quantity.as_ref().unwrap().value, -4.0);
            }
        }
        let map = CodeMap::default();
        let all: std::collections::BTreeSet<String> = map.figures().map(String::from).collect();
        assert_eq!(used, all);
    }
}
