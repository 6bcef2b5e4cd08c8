//! A patient's sessions for their progress: a page of rows with each
//! session's calibration, and every session of a time range for the
//! trends and adherence. Both read the stored summaries (the `state`
//! column), never frames; each is one query.

use super::sessions::session_from_row;
use super::{Result, StorageError, Store};
use crate::kinematics::CalibrationMethod;
use crate::session::SessionRecord;
use serde::Deserialize;
use sqlx::Row;

/// What a progress row says of a session's calibration.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CalibrationQuality {
    pub method: CalibrationMethod,
    /// The least still sensor's movement during the still window, and the
    /// largest jitter, degrees.
    pub worst_stillness_deg: f64,
    pub worst_jitter_deg: f64,
}

/// The part of a stored calibration's body a progress row needs (serde
/// passes over the rest).
#[derive(Deserialize)]
struct QualityBody {
    method: String,
    stillness_deg: Vec<f64>,
    jitter_deg: Vec<f64>,
}

impl Store {
    /// A page of `patient_id`'s sessions that started in `[since, until)`,
    /// oldest first, after `(started_at_us, session_id)`, with their
    /// calibrations' quality.
    pub async fn progress_page(
        &self,
        patient_id: &str,
        (since, until): (i64, i64),
        after: Option<(i64, &str)>,
        limit: i64,
    ) -> Result<Vec<(SessionRecord, CalibrationQuality)>> {
        let (t, id) = after.unwrap_or((i64::MIN, ""));
        let rows = sqlx::query(concat!(
            "SELECT ",
            session_columns!("s."),
            ", c.body FROM sessions s JOIN calibrations c \
             ON c.tenant_id = s.tenant_id AND c.calibration_id = s.calibration_id \
             WHERE s.tenant_id = $1 AND s.patient_id = $2 \
             AND s.started_at_us >= $3 AND s.started_at_us < $4 \
             AND (s.started_at_us > $5 OR (s.started_at_us = $5 AND s.session_id > $6))",
            kept!("s"),
            " ORDER BY s.started_at_us, s.session_id LIMIT $7"
        ))
        .bind(&self.tenant)
        .bind(patient_id)
        .bind(since)
        .bind(until)
        .bind(t)
        .bind(id)
        .bind(limit)
        .fetch_all(&self.pool)
        .await?;
        rows.iter()
            .map(|r| {
                let record = session_from_row(r)?;
                let body: String = r.try_get(13)?;
                let quality = quality_of(&body).map_err(|reason| StorageError::Corrupt {
                    what: "calibration",
                    id: record.calibration_id.clone(),
                    reason,
                })?;
                Ok((record, quality))
            })
            .collect()
    }

    /// Every session of `patient_id` that started in `[since, until)`,
    /// oldest first; `None` when there is no such patient (in this
    /// tenant). One query: the patient left-joined with its sessions.
    pub async fn progress_sessions(
        &self,
        patient_id: &str,
        (since, until): (i64, i64),
    ) -> Result<Option<Vec<SessionRecord>>> {
        let rows = sqlx::query(concat!(
            "SELECT ",
            session_columns!("s."),
            " FROM patients p LEFT JOIN sessions s \
             ON s.tenant_id = p.tenant_id AND s.patient_id = p.patient_id \
             AND s.started_at_us >= $3 AND s.started_at_us < $4 \
             WHERE p.tenant_id = $1 AND p.patient_id = $2 AND p.erasing_since_us IS NULL \
             ORDER BY s.started_at_us, s.session_id"
        ))
        .bind(&self.tenant)
        .bind(patient_id)
        .bind(since)
        .bind(until)
        .fetch_all(&self.pool)
        .await?;
        if rows.is_empty() {
            return Ok(None);
        }
        let mut out = Vec::with_capacity(rows.len());
        for r in &rows {
            // The patient's row without a session: no session in range.
            if r.try_get::<Option<String>, _>(0)?.is_some() {
                out.push(session_from_row(r)?);
            }
        }
        Ok(Some(out))
    }
}

fn quality_of(body: &str) -> std::result::Result<CalibrationQuality, String> {
    let b: QualityBody = serde_json::from_str(body).map_err(|e| e.to_string())?;
    let method = CalibrationMethod::parse(&b.method)
        .ok_or_else(|| format!("unknown calibration method `{}`", b.method))?;
    let worst = |v: &[f64]| v.iter().cloned().fold(0.0, f64::max);
    Ok(CalibrationQuality {
        method,
        worst_stillness_deg: worst(&b.stillness_deg),
        worst_jitter_deg: worst(&b.jitter_deg),
    })
}
