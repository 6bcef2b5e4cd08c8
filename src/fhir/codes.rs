//! The codes the export puts on each figure: gaitq's own CodeSystem code
//! for every figure, and a LOINC coding only where LOINC means the same
//! thing. The map is data (`codes.json`, built in); a clinic overrides
//! entries with its own file of the same shape.

use super::resources::{CodeableConcept, Coding};
use crate::kinematics::Side;
use serde::Deserialize;
use std::collections::BTreeMap;

pub const LOINC: &str = "http://loinc.org";
const BUILT_IN: &str = include_str!("codes.json");

#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct CodeFile {
    #[serde(rename = "_comment", default)]
    _comment: Option<String>,
    #[serde(default)]
    system: Option<String>,
    figures: BTreeMap<String, FigureCodes>,
}

#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
struct FigureCodes {
    display: String,
    #[serde(default)]
    loinc: Option<Sided>,
}

#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
struct Sided {
    left: LoincCode,
    right: LoincCode,
}

#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
struct LoincCode {
    code: String,
    display: String,
}

/// The figures' codes.
#[derive(Clone, Debug)]
pub struct CodeMap {
    system: String,
    figures: BTreeMap<String, FigureCodes>,
}

impl Default for CodeMap {
    /// The built-in map.
    fn default() -> CodeMap {
        // A unit test parses the built-in file.
        CodeMap::parse(BUILT_IN).expect("the built-in FHIR code map parses")
    }
}

impl CodeMap {
    fn parse(json: &str) -> Result<CodeMap, String> {
        let f: CodeFile = serde_json::from_str(json).map_err(|e| e.to_string())?;
        Ok(CodeMap {
            system: f.system.unwrap_or_default(),
            figures: f.figures,
        })
    }

    /// The built-in map with a clinic's file over it: its entries replace
    /// the built-in ones of the same figure, its `system` the CodeSystem.
    /// A figure gaitq does not export is an error (a typo would otherwise
    /// change nothing, silently).
    pub fn with_overrides(json: &str) -> Result<CodeMap, String> {
        let mut map = CodeMap::default();
        let over = CodeMap::parse(json)?;
        for (figure, codes) in over.figures {
            if !map.figures.contains_key(&figure) {
                return Err(format!(
                    "unknown figure {figure:?}: gaitq exports no such figure"
                ));
            }
            map.figures.insert(figure, codes);
        }
        if !over.system.is_empty() {
            map.system = over.system;
        }
        Ok(map)
    }

    /// gaitq's CodeSystem.
    pub fn system(&self) -> &str {
        &self.system
    }

    /// The figure's codes: gaitq's, then LOINC's for this side where the
    /// map has one. `None` for a figure the map lacks.
    pub fn concept(&self, figure: &str, side: Option<Side>) -> Option<CodeableConcept> {
        let f = self.figures.get(figure)?;
        let mut coding = vec![Coding {
            system: self.system.clone(),
            code: figure.to_owned(),
            display: Some(f.display.clone()),
        }];
        if let (Some(l), Some(side)) = (&f.loinc, side) {
            let c = match side {
                Side::Left => &l.left,
                Side::Right => &l.right,
            };
            coding.push(Coding {
                system: LOINC.into(),
                code: c.code.clone(),
                display: Some(c.display.clone()),
            });
        }
        Some(CodeableConcept {
            coding,
            text: Some(f.display.clone()),
        })
    }

    /// Every figure of the map, for checking it covers the export.
    pub fn figures(&self) -> impl Iterator<Item = &str> {
        self.figures.keys().map(String::as_str)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_built_in_map_puts_loinc_only_on_the_knee_range_of_motion_exercise() {
        let map = CodeMap::default();
        assert_eq!(map.system(), "urn:gaitq:figure");
        let loinc = |figure: &str, side| {
            map.concept(figure, Some(side))
                .unwrap()
                .coding
                .iter()
                .filter(|c| c.system == LOINC)
                .map(|c| c.code.clone())
                .collect::<Vec<_>>()
        };
        assert_eq!(loinc("knee-flexion-rom", Side::Right), ["41347-6"]);
        assert_eq!(loinc("knee-flexion-rom", Side::Left), ["41343-5"]);
        assert_eq!(loinc("knee-extension-rom", Side::Right), ["41349-2"]);
        assert_eq!(loinc("knee-extension-rom", Side::Left), ["41345-0"]);
        let with_loinc: Vec<&str> = map
            .figures()
            .filter(|f| !loinc(f, Side::Left).is_empty())
            .collect();
        assert_eq!(with_loinc, ["knee-extension-rom", "knee-flexion-rom"]);
    }

    #[test]
    fn a_clinic_file_replaces_entries_and_refuses_unknown_figures() {
        let map = CodeMap::with_overrides(
            r#"{"system": "https://clinic.example/cs", "figures": {"cadence": {"display": "Kadenz"}}}"#,
        )
        .unwrap();
        let c = map.concept("cadence", None).unwrap();
        assert_eq!(c.coding[0].system, "https://clinic.example/cs");
        assert_eq!(c.coding[0].display.as_deref(), Some("Kadenz"));
        assert!(map.concept("knee-flexion-rom", None).is_some());
        let e =
            CodeMap::with_overrides(r#"{"figures": {"cadense": {"display": "x"}}}"#).unwrap_err();
        assert!(e.contains("cadense"), "{e}");
        let e =
            CodeMap::with_overrides(r#"{"figures": {"cadence": {"display": "x", "lonic": 1}}}"#)
                .unwrap_err();
        assert!(e.contains("lonic"), "{e}");
    }
}
