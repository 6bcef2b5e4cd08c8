//! `gaitq serve --config gaitq.toml`: every option of `serve` from a TOML
//! file, under the command line and the environment. The file's values
//! become the options' defaults, so the order is: command line, then
//! `GAITQ_*` variables, then the file, then the built-in defaults.

use anyhow::{Context, Result, bail};
use figment::Figment;
use figment::providers::{Format, Toml};
use figment::value::Value;
use std::ffi::OsString;

/// The config file named by `--config PATH` (or `GAITQ_CONFIG`) of a
/// `serve` command line.
pub fn config_path(args: &[OsString]) -> Option<OsString> {
    if args.get(1).and_then(|a| a.to_str()) != Some("serve") {
        return None;
    }
    let mut it = args.iter().skip(2);
    while let Some(a) = it.next() {
        let a = a.to_str().unwrap_or("");
        if a == "--config" {
            return it.next().cloned();
        }
        if let Some(p) = a.strip_prefix("--config=") {
            return Some(p.into());
        }
    }
    std::env::var_os("GAITQ_CONFIG")
}

/// `serve`'s command with the file's values as its defaults.
pub fn with_file_defaults(mut cmd: clap::Command, path: &OsString) -> Result<clap::Command> {
    let shown = std::path::Path::new(path).display().to_string();
    let dict = Figment::new()
        .merge(Toml::file_exact(path))
        .extract::<figment::value::Dict>()
        .with_context(|| format!("reading the config file {shown}"))?;
    let serve = cmd
        .find_subcommand_mut("serve")
        .expect("serve is a command");
    let known: Vec<String> = serve
        .get_arguments()
        .map(|a| a.get_id().as_str().to_owned())
        .collect();
    for (key, value) in dict {
        if !known.contains(&key) || key == "config" {
            bail!(
                "{shown}: `{key}` is not an option of serve (options are written with underscores, e.g. max_batch_frames)"
            );
        }
        let values: Vec<String> = match &value {
            Value::Array(_, items) => items.iter().map(text).collect::<Result<_>>()?,
            v => vec![text(v)?],
        };
        *serve = std::mem::take(serve).mut_arg(key.as_str(), |a| a.default_values(values));
    }
    Ok(cmd)
}

/// A TOML scalar as the text clap parses.
fn text(v: &Value) -> Result<String> {
    Ok(match v {
        Value::String(_, s) => s.clone(),
        Value::Bool(_, b) => b.to_string(),
        Value::Num(_, n) => n
            .to_i128()
            .map(|i| i.to_string())
            .or_else(|| n.to_f64().map(|f| f.to_string()))
            .context("a number that is neither an integer nor a float")?,
        other => bail!("`{other:?}` is not a value an option takes"),
    })
}
