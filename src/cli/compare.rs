//! `gaitq compare`: RMSE, bias and CMC per angle between two angle files.

use anyhow::{Result, bail};
use clap::Args;
use gaitq::formats;
use std::path::PathBuf;

#[derive(Debug, Args)]
pub struct CompareArgs {
    /// The reference angles (an optical system's, say), gaitq's angles CSV format.
    pub reference: PathBuf,
    /// The angles to compare with it.
    pub other: PathBuf,
    /// Cut the common time span into this many cycles for the CMC.
    #[arg(long, default_value_t = 1)]
    pub cycles: usize,
}

pub fn compare(a: CompareArgs) -> Result<()> {
    let (x, y) = (
        formats::read_angles(&a.reference)?,
        formats::read_angles(&a.other)?,
    );
    let rows = gaitq::analysis::compare(&x, &y, a.cycles);
    if rows.is_empty() {
        bail!(
            "{} and {} share no time span or no angle",
            a.reference.display(),
            a.other.display()
        );
    }
    println!(
        "{} (reference) vs {}, {} cycle(s) for the CMC",
        a.reference.display(),
        a.other.display(),
        a.cycles.max(1)
    );
    println!(
        "  {:<30} {:>7} {:>9} {:>9} {:>7}",
        "angle", "frames", "RMSE°", "bias°", "CMC"
    );
    for r in rows {
        let cmc = r.cmc.map_or("-".to_owned(), |c| format!("{c:.3}"));
        println!(
            "  {:<30} {:>7} {:>9.3} {:>9.3} {:>7}",
            r.column, r.frames, r.rmse, r.bias, cmc
        );
    }
    Ok(())
}
