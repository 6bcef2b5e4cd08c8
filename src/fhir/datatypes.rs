//! The datatypes the resources are made of: quantities in UCUM, body
//! sites in SNOMED CT, categories, reasons for an absent value.

use super::figures::{Absent, Category, Unit, Value};
use super::resources::*;
use crate::kinematics::{JointKind, Side};
use uuid::Uuid;

const UCUM: &str = "http://unitsofmeasure.org";
const SNOMED: &str = "http://snomed.info/sct";

/// SNOMED CT body structures (to re-check against a release): the joint
/// of a side, or the side's lower limb for a figure of no one joint.
pub(super) fn body_site(side: Side, joint: Option<JointKind>) -> CodeableConcept {
    let (code, display) = match (joint, side) {
        (Some(JointKind::Knee), Side::Right) => ("6757004", "Right knee region structure"),
        (Some(JointKind::Knee), Side::Left) => ("82169009", "Left knee region structure"),
        (Some(JointKind::Hip), Side::Right) => ("287579007", "Right hip region structure"),
        (Some(JointKind::Hip), Side::Left) => ("287679003", "Left hip region structure"),
        (Some(JointKind::Ankle), Side::Right) => ("6685009", "Right ankle region structure"),
        (Some(JointKind::Ankle), Side::Left) => ("51636004", "Left ankle region structure"),
        (None, Side::Right) => ("62175007", "Structure of right lower limb"),
        (None, Side::Left) => ("32153003", "Structure of left lower limb"),
    };
    CodeableConcept {
        coding: vec![Coding {
            system: SNOMED.into(),
            code: code.into(),
            display: Some(display.into()),
        }],
        text: None,
    }
}

pub(super) fn quantity(v: f64, unit: Unit) -> Quantity {
    let (code, unit, decimals) = match unit {
        Unit::Degrees => ("deg", "deg", 2),
        Unit::PerMinute => ("/min", "steps/min", 2),
        Unit::Seconds => ("s", "s", 3),
        Unit::Percent => ("%", "%", 2),
    };
    let scale = 10f64.powi(decimals);
    let value = (v * scale).round() / scale;
    Quantity {
        value: if value == 0.0 { 0.0 } else { value },
        unit: unit.into(),
        system: UCUM.into(),
        code: code.into(),
    }
}

pub(super) fn absent_reason(a: &Absent) -> CodeableConcept {
    CodeableConcept {
        coding: vec![Coding {
            system: "http://terminology.hl7.org/CodeSystem/data-absent-reason".into(),
            code: a.code.into(),
            display: None,
        }],
        text: Some(a.text.clone()),
    }
}

pub(super) fn category(c: Category) -> CodeableConcept {
    let code = match c {
        Category::Exam => "exam",
        Category::Activity => "activity",
    };
    CodeableConcept {
        coding: vec![Coding {
            system: "http://terminology.hl7.org/CodeSystem/observation-category".into(),
            code: code.into(),
            display: None,
        }],
        text: None,
    }
}

pub(super) fn reference(uuid: Uuid) -> Reference {
    Reference {
        reference: Some(format!("urn:uuid:{uuid}")),
        ..Reference::default()
    }
}

/// A value as FHIR spells it: one of these is set, or none.
#[derive(Default)]
pub(super) struct Values {
    pub quantity: Option<Quantity>,
    pub integer: Option<i64>,
    pub sampled: Option<SampledData>,
    pub absent: Option<CodeableConcept>,
}

pub(super) fn values(v: &Value) -> Values {
    match v {
        Value::Quantity(x, u) => Values {
            quantity: Some(quantity(*x, *u)),
            ..Values::default()
        },
        Value::Integer(n) => Values {
            integer: Some(*n),
            ..Values::default()
        },
        Value::Curve { period_ms, data } => Values {
            sampled: Some(SampledData {
                origin: quantity(0.0, Unit::Degrees),
                period: (period_ms * 1000.0).round() / 1000.0,
                dimensions: 1,
                data: data.clone(),
            }),
            ..Values::default()
        },
        Value::InComponents => Values::default(),
        Value::Absent(a) => Values {
            absent: Some(absent_reason(a)),
            ..Values::default()
        },
    }
}
