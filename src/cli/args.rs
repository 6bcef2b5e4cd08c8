//! Argument groups that several commands share, and the file writer they use.

use anyhow::{Context, Result, bail};
use clap::Args;
use gaitq::analysis::Window;
use gaitq::grpc::client::{CalibrationRequest, Credentials};
use gaitq::kinematics::{CalibrationMethod, CalibrationOptions, ForwardAxis, LegHeadings};
use gaitq::model::Recording;
use gaitq::storage::DatabaseUrl;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

/// Calibration settings shared by every command that calibrates.
#[derive(Debug, Args)]
pub struct CalibrationArgs {
    /// n-pose (still, the heading from the declared pelvis axis) or walking
    /// (the N-pose, then walking or sit-to-stands: the heading from the knees).
    #[arg(long, value_name = "METHOD", default_value = "n-pose", value_parser = parse_method)]
    pub method: CalibrationMethod,
    /// Walking: the movement after the N-pose, seconds (at most 60).
    #[arg(long, value_name = "S", default_value_t = 30.0)]
    pub walk_seconds: f64,
    /// Walking: when the movement cannot calibrate, use the N-pose method
    /// (with a warning) instead of failing.
    #[arg(long)]
    pub fallback_to_static: bool,
    /// Walking: the legs' headings against the pelvis sensor's. auto:
    /// trusted while every knee's and ankle's two sensors agree within 5°;
    /// independent beyond 30° (6-D fusion), and in between if that turns
    /// the legs apart by no more than twice the largest disagreement plus
    /// 3° (misled magnetometers). independent: linked through
    /// the hips, assuming hip adduction does not follow flexion (real gait
    /// breaks that in part: README.md, "Walking calibration"), with the
    /// pelvis's heading from the declared axis. trusted: the magnetometers'.
    #[arg(long, value_name = "HOW", default_value = "auto", value_parser = parse_leg_headings)]
    pub leg_headings: LegHeadings,
    /// Walking: the same as --leg-headings independent.
    #[arg(long, conflicts_with = "leg_headings")]
    pub independent_headings: bool,
    /// Calibrate on the first S seconds of the recording (the still N-pose).
    #[arg(long, value_name = "S", default_value_t = 2.0, conflicts_with_all = ["npose_from", "npose_to"])]
    pub npose_seconds: f64,
    /// Start of the still window, seconds of recording time (with --npose-to).
    #[arg(long, value_name = "T0", requires = "npose_to")]
    pub npose_from: Option<f64>,
    /// End of the still window (exclusive).
    #[arg(long, value_name = "T1", requires = "npose_from")]
    pub npose_to: Option<f64>,
    /// The pelvis sensor's axis that points forward: `+z`, `-x`, … or `x,y,z`.
    #[arg(
        long,
        value_name = "AXIS",
        default_value = "+z",
        allow_hyphen_values = true
    )]
    pub pelvis_forward_axis: ForwardAxis,
    /// The largest angle a sensor may move during calibration, degrees.
    #[arg(long, value_name = "DEG", default_value_t = CalibrationOptions::DEFAULT_STILLNESS_LIMIT_DEG)]
    pub stillness_limit_deg: f64,
}

impl CalibrationArgs {
    pub fn window(&self) -> Result<Window> {
        match (self.npose_from, self.npose_to) {
            (Some(a), Some(b)) if b > a => Ok(Window::Between(a, b)),
            (Some(a), Some(b)) => bail!("--npose-to ({b}) must be after --npose-from ({a})"),
            _ if self.npose_seconds > 0.0 => Ok(Window::FirstSeconds(self.npose_seconds)),
            _ => bail!(
                "--npose-seconds must be positive, got {}",
                self.npose_seconds
            ),
        }
    }

    fn leg_headings(&self) -> LegHeadings {
        if self.independent_headings {
            LegHeadings::Independent
        } else {
            self.leg_headings
        }
    }

    pub fn options(&self) -> CalibrationOptions {
        CalibrationOptions {
            pelvis_forward_axis: self.pelvis_forward_axis,
            stillness_limit_deg: self.stillness_limit_deg,
            fallback_to_static: self.fallback_to_static,
            leg_headings: self.leg_headings(),
            ..CalibrationOptions::default()
        }
    }

    /// The frames to calibrate on and the options, for `rec`: the still
    /// window, or for walking the N-pose and the movement after it.
    pub fn resolve(&self, rec: &Recording) -> Result<(Window, CalibrationOptions)> {
        let window = self.window()?;
        let options = self.options();
        if self.method == CalibrationMethod::NPose {
            return Ok((window, options));
        }
        if !(self.walk_seconds > 0.0 && self.walk_seconds <= 60.0) {
            bail!(
                "--walk-seconds must be more than 0 and at most 60, got {}",
                self.walk_seconds
            );
        }
        Ok(gaitq::analysis::walking_window_after(
            rec,
            window,
            self.walk_seconds,
            &options,
        ))
    }

    /// What a client asks the server for.
    pub fn request(&self) -> Result<CalibrationRequest> {
        let npose_seconds = match (self.npose_from, self.npose_to) {
            (Some(_), Some(_)) if self.method == CalibrationMethod::Walking => {
                bail!("--method walking calibrates on the recording's start: use --npose-seconds")
            }
            _ => self.npose_seconds,
        };
        Ok(CalibrationRequest {
            method: self.method,
            pelvis_forward_axis: self.pelvis_forward_axis.to_string(),
            npose_seconds,
            fallback_to_static: self.fallback_to_static,
            leg_headings: self.leg_headings(),
        })
    }
}

fn parse_leg_headings(s: &str) -> Result<LegHeadings, String> {
    LegHeadings::ALL
        .into_iter()
        .find(|h| h.name() == s)
        .ok_or_else(|| format!("unknown leg headings `{s}` (auto, trusted, independent)"))
}

fn parse_method(s: &str) -> Result<CalibrationMethod, String> {
    CalibrationMethod::parse(&s.replace('-', "_"))
        .ok_or_else(|| format!("unknown calibration method `{s}` (n-pose, walking)"))
}

#[derive(Debug, Args)]
pub struct DatabaseArgs {
    /// sqlite://PATH, sqlite::memory: or postgres://USER@HOST:PORT/DB.
    #[arg(
        long = "database",
        env = "GAITQ_DATABASE_URL",
        default_value = "sqlite://gaitq.db"
    )]
    pub database: DatabaseUrl,
}

/// Writes a file through a buffered writer, naming it in any error.
pub fn write_file(
    path: &Path,
    f: impl FnOnce(&mut BufWriter<File>) -> std::io::Result<()>,
) -> Result<()> {
    let file = File::create(path).with_context(|| format!("creating {}", path.display()))?;
    let mut w = BufWriter::new(file);
    f(&mut w)
        .and_then(|_| w.flush())
        .with_context(|| format!("writing {}", path.display()))
}

/// How a client command reaches a secured server.
#[derive(Debug, Args)]
pub struct ClientArgs {
    /// The CA of the server's certificate (PEM); the server URL is then `https://`.
    #[arg(long, value_name = "PEM")]
    pub ca: Option<PathBuf>,
    /// A client certificate (PEM) for mutual TLS, with --key.
    #[arg(long, value_name = "PEM", requires = "key")]
    pub cert: Option<PathBuf>,
    /// The client certificate's private key (PEM).
    #[arg(long, value_name = "PEM", requires = "cert")]
    pub key: Option<PathBuf>,
    /// A bearer token (a JWT), sent as `authorization: Bearer …`.
    #[arg(long, env = "GAITQ_TOKEN", hide_env_values = true)]
    pub token: Option<String>,
}

impl ClientArgs {
    pub fn credentials(&self) -> Result<Credentials> {
        let read =
            |p: &PathBuf| std::fs::read(p).with_context(|| format!("reading {}", p.display()));
        Ok(Credentials {
            ca_pem: self.ca.as_ref().map(read).transpose()?,
            identity: match (&self.cert, &self.key) {
                (Some(c), Some(k)) => Some((read(c)?, read(k)?)),
                _ => None,
            },
            token: self.token.clone(),
        })
    }
}
