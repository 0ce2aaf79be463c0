//! Names of the files of an animation: `out_{frame:04}.tlfr` names frame 7 `out_0007.tlfr`.

use anyhow::bail;
use std::path::{Path, PathBuf};

/// The placeholder's opening; it closes with `}` or `:0N}` (zero-padded to N digits).
const OPENING: &str = "{frame";

/// A file name with `{frame}` or `{frame:0N}` placeholders, one file per frame.
#[derive(Clone, Debug, PartialEq)]
pub struct FrameNames {
    /// The name, split at its placeholders: text, then a placeholder's width (0: none), ...
    pieces: Vec<Piece>,
}

#[derive(Clone, Debug, PartialEq)]
enum Piece {
    Text(String),
    Frame { digits: usize },
}

impl FrameNames {
    /// Parses `path`; refuses a malformed placeholder (`{frame:4}`, `{frame` with no `}`).
    pub fn parse(path: &Path) -> anyhow::Result<FrameNames> {
        let Some(text) = path.to_str() else {
            if path.to_string_lossy().contains(OPENING) {
                bail!("{}: a frame name pattern must be UTF-8", path.display());
            }
            return Ok(FrameNames {
                pieces: vec![Piece::Text(path.to_string_lossy().into_owned())],
            });
        };
        let mut pieces = Vec::new();
        let mut rest = text;
        while let Some(at) = rest.find(OPENING) {
            pieces.push(Piece::Text(rest[..at].to_string()));
            let after = &rest[at + OPENING.len()..];
            let Some(close) = after.find('}') else {
                bail!("{}: `{{frame` is not closed by `}}`", path.display());
            };
            pieces.push(Piece::Frame {
                digits: padding(&after[..close], path)?,
            });
            rest = &after[close + 1..];
        }
        pieces.push(Piece::Text(rest.to_string()));
        Ok(FrameNames { pieces })
    }

    /// Whether the name changes with the frame.
    pub fn has_placeholder(&self) -> bool {
        self.pieces.iter().any(|p| matches!(p, Piece::Frame { .. }))
    }

    /// The name of frame `frame`.
    pub fn name(&self, frame: u32) -> PathBuf {
        let mut name = String::new();
        for piece in &self.pieces {
            match piece {
                Piece::Text(text) => name.push_str(text),
                Piece::Frame { digits } => name.push_str(&format!("{frame:0digits$}")),
            }
        }
        PathBuf::from(name)
    }
}

/// The digits of a placeholder's format: `""` (none) or `":0N"`.
fn padding(format: &str, path: &Path) -> anyhow::Result<usize> {
    if format.is_empty() {
        return Ok(0);
    }
    let digits = format
        .strip_prefix(":0")
        .and_then(|n| n.parse::<usize>().ok());
    match digits {
        Some(n) if (1..=10).contains(&n) => Ok(n),
        _ => bail!(
            "{}: `{{frame{format}}}` is not a frame placeholder; write `{{frame}}` or \
             `{{frame:0N}}` with N digits, e.g. `{{frame:04}}`",
            path.display()
        ),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn names(text: &str) -> anyhow::Result<FrameNames> {
        FrameNames::parse(Path::new(text))
    }

    #[test]
    fn placeholders_take_the_frame_number() {
        let pattern = names("renders/out_{frame:04}.tlfr").unwrap();
        assert!(pattern.has_placeholder());
        assert_eq!(pattern.name(7), PathBuf::from("renders/out_0007.tlfr"));
        assert_eq!(pattern.name(12345), PathBuf::from("renders/out_12345.tlfr"));
        let plain = names("f{frame}_{frame:02}.exr").unwrap();
        assert_eq!(plain.name(3), PathBuf::from("f3_03.exr"));
    }

    #[test]
    fn names_without_placeholders_stay_as_they_are() {
        let pattern = names("out{1}.tlfr").unwrap();
        assert!(!pattern.has_placeholder());
        assert_eq!(pattern.name(5), PathBuf::from("out{1}.tlfr"));
    }

    #[test]
    fn malformed_placeholders_are_refused() {
        for bad in [
            "a_{frame:4}.tlfr",
            "a_{frame.tlfr",
            "a_{frame:0x}.tlfr",
            "{frames}.exr",
        ] {
            let err = names(bad).unwrap_err().to_string();
            assert!(err.starts_with(bad), "{bad}: {err}");
        }
    }
}
