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
    /// an infinite PSNR, printed as `null`, and images smaller than SSIM's 11x11 window
    /// have no SSIM, printed as `null`.
    #[arg(long)]
    pub json: bool,
}

/// The three figures `tlfr compare` reports.
struct Scores {
    psnr: f64,
    relmse: f64,
    /// `None` for images smaller than SSIM's window.
    ssim: Option<f64>,
}

/// Reads both images and prints PSNR (dB), relMSE and SSIM.
pub fn run(args: &Args) -> anyhow::Result<()> {
    let test = image::read(&args.test)?;
    let reference = image::read(&args.reference)?;
    let scores = Scores {
        psnr: metrics::psnr(&test, &reference)?,
        relmse: metrics::relmse(&test, &reference)?,
        ssim: match test.width.min(test.height) >= metrics::SSIM_WINDOW {
            true => Some(metrics::ssim(&test, &reference)?),
            false => None,
        },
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
    let ssim = match scores.ssim {
        Some(ssim) => format!("{ssim:.6}"),
        None => format!(
            "n/a (needs images of at least {0}x{0} pixels)",
            metrics::SSIM_WINDOW
        ),
    };
    format!(
        "PSNR    {psnr}\nrelMSE  {:.6e}\nSSIM    {ssim}\n",
        scores.relmse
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
            ssim: Some(1.0),
        };
        let text = to_json(&scores).to_string();
        let parsed: serde_json::Value = serde_json::from_str(&text).unwrap();
        assert!(parsed["psnr"].is_null());
        assert_eq!(parsed["ssim"], 1.0);
        assert!(to_text(&scores).contains("inf"));
    }

    #[test]
    fn small_images_have_no_ssim_but_their_other_scores() {
        let scores = Scores {
            psnr: 31.5,
            relmse: 0.01,
            ssim: None,
        };
        let parsed = to_json(&scores);
        assert!(parsed["ssim"].is_null());
        assert_eq!(parsed["psnr"], 31.5);
        assert!(to_text(&scores).contains("SSIM    n/a (needs images of at least 11x11"));
    }
}
