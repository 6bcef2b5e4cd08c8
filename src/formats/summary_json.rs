//! A recording's summary as JSON: per-angle figures, gait figures or
//! repetitions, calibration quality. Field names are part of the contract.

use crate::analysis::Analysis;
use crate::kinematics::stats::AngleStats;
use crate::kinematics::{AngleKind, Joint, JointKind, SEGMENTS};
use serde_json::{Value, json};

pub fn summary(a: &Analysis, source: &str) -> Value {
    let mut stats = AngleStats::default();
    for f in &a.angles.frames {
        stats.push(f);
    }
    let angles: Vec<Value> = Joint::ALL
        .iter()
        .flat_map(|j| AngleKind::ALL.map(|k| (*j, k)))
        .filter_map(|(j, k)| {
            let s = stats.get(j.index(), k.index())?;
            Some(json!({"angle": j.angle_column(k), "min": s.min, "max": s.max, "mean": s.mean, "range_of_motion": s.range()}))
        })
        .collect();
    let side = |s: &crate::kinematics::gait::SideGait| {
        json!({
            "strides": s.strides,
            "stride_time_mean_s": s.stride_time_mean_s,
            "stride_time_cv_pct": s.stride_time_cv_pct,
            "stance_fraction": s.stance_fraction,
            "initial_contacts_s": s.events.initial_contacts,
            "toe_offs_s": s.events.toe_offs,
        })
    };
    let gait = a.gait.as_ref().map(|g| {
        let mut sym = serde_json::Map::new();
        for (jk, kind) in [JointKind::Hip, JointKind::Knee, JointKind::Ankle].into_iter().enumerate() {
            for (k, name) in kind.angle_names().iter().enumerate() {
                sym.insert(format!("{}_{name}", kind.name()), json!(g.rom_symmetry_pct[jk][k]));
            }
        }
        json!({"cadence_steps_per_min": g.cadence_steps_per_min, "left": side(&g.left), "right": side(&g.right), "rom_symmetry_pct": sym})
    });
    let cal = &a.calibration;
    json!({
        "source": source,
        "frames": a.angles.len(),
        "duration_s": a.angles.times.last().zip(a.angles.times.first()).map_or(0.0, |(b, a)| b - a),
        "angles": angles,
        "gait": gait,
        "repetitions": a.repetitions.map(|(j, n)| json!({"angle": j.angle_column(AngleKind::Flexion), "count": n})),
        "calibration": {
            "method": cal.method.name(),
            "heading_deg": cal.heading_rad.to_degrees(),
            "pelvis_forward_axis": cal.pelvis_forward_axis.to_string(),
            "stillness_deg": SEGMENTS.iter().map(|s| (s.name().to_owned(), json!(cal.quality[s.index()].stillness_deg))).collect::<serde_json::Map<_, _>>(),
            "jitter_deg": SEGMENTS.iter().map(|s| (s.name().to_owned(), json!(cal.quality[s.index()].jitter_deg))).collect::<serde_json::Map<_, _>>(),
            "walking": cal.walking.as_ref().map(|w| json!({
                "npose_frames": w.npose_frames,
                "movement_frames": w.movement_frames,
                "declared_axis_error_deg": w.declared_axis_error_deg,
                "legs_linked": w.legs_linked,
                "sensors_disagree": w.sensors_disagree,
                "undetermined_joints": Joint::ALL.iter().filter(|j| w.heading.undetermined[j.index()].is_some()).map(|j| j.name()).collect::<Vec<_>>(),
                "knees": w.knees.iter().map(|k| json!({
                    "side": k.side.name(),
                    "hinge_fit": k.hinge_fit,
                    "excitation": k.excitation,
                    "cycles": k.cycles,
                    "heading_agreement_deg": k.heading_agreement_deg,
                    "used": k.used,
                })).collect::<Vec<_>>(),
            })),
            "warnings": cal.warnings,
        },
    })
}
