//! `tlfr compare TEST REF`: image quality against a reference.

use super::print_stdout;
use serde_json::json;
use std::path::PathBuf;
use tlfr_core::{image, metrics};

/// Arguments of `tlfr compare`.
#[derive(clap::Args)]
pub struct Args {
    /// Image to judge (.exr or .pfm).
    pub test: PathBuf,
    /// Reference image of the same size (.exr or .pfm).
    pub reference: PathBuf,
    /// Print one JSON object `{"psnr": .., "relmse": .., "ssim": ..}`; identical images have
    /// an infinite PSNR, printed as `null`.
    #[arg(long)]
    pub json: bool,
}

/// The three figures `tlfr compare` reports.
struct Scores {
    psnr: f64,
    relmse: f64,
    ssim: f64,
}

/// Reads both images and prints PSNR (dB), relMSE and SSIM.
pub fn run(args: &Args) -> anyhow::Result<()> {
    let test = image::read(&args.test)?;
    let reference = image::read(&args.reference)?;
    let scores = Scores {
        psnr: metrics::psnr(&test, &reference)?,
        relmse: metrics::relmse(&test, &reference)?,
        ssim: metrics::ssim(&test, &reference)?,
    };
    let text = if args.json {
        format!("{}\n", to_json(&scores))
    } else {
        to_text(&scores)
    };
    print_stdout(&text)
}

/// serde_json writes non-finite numbers as `null`, which is what an infinite PSNR becomes.
fn to_json(scores: &Scores) -> serde_json::Value {
    json!({"psnr": scores.psnr, "relmse": scores.relmse, "ssim": scores.ssim})
}

fn to_text(scores: &Scores) -> String {
    let psnr = if scores.psnr.is_finite() {
        format!("{:.3} dB", scores.psnr)
    } else {
        "inf (identical images)".to_string()
    };
    format!(
        "PSNR    {psnr}\nrelMSE  {:.6e}\nSSIM    {:.6}\n",
        scores.relmse, scores.ssim
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn infinite_psnr_is_valid_json() {
        let scores = Scores {
            psnr: f64::INFINITY,
            relmse: 0.0,
            ssim: 1.0,
        };
        let text = to_json(&scores).to_string();
        let parsed: serde_json::Value = serde_json::from_str(&text).unwrap();
        assert!(parsed["psnr"].is_null());
        assert_eq!(parsed["ssim"], 1.0);
        assert!(to_text(&scores).contains("inf"));
    }
}
