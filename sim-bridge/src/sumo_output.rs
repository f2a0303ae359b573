//! Reading SUMO's own XML outputs (the collision output, the SSM device's): one error
//! type that names the output, the file and what is wrong, and the reading that every
//! output shares. The outputs' modules ([`crate::collision_log`], [`crate::ssm_log`])
//! say what their elements hold.

use std::path::{Path, PathBuf};

/// Reading one of SUMO's outputs failed.
#[derive(Debug, thiserror::Error)]
pub enum OutputError {
    /// The file could not be read.
    #[error("cannot read SUMO's {output} {path}: {source}")]
    Io {
        /// Which output (`"collision output"`, `"SSM output"`).
        output: &'static str,
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// The file is not well-formed XML.
    #[error("SUMO's {output} {path} is not well-formed XML: {source}")]
    Xml {
        /// Which output.
        output: &'static str,
        /// The file.
        path: PathBuf,
        /// The parser's complaint.
        source: roxmltree::Error,
    },
    /// An element lacks an attribute, or it does not parse.
    #[error("SUMO's {output} {path}: {element} {index} has no valid `{attribute}`")]
    Attribute {
        /// Which output.
        output: &'static str,
        /// The file.
        path: PathBuf,
        /// The element's name.
        element: &'static str,
        /// The element's index in the file (0 first).
        index: usize,
        /// The attribute.
        attribute: &'static str,
    },
}

/// Why an output's text did not parse (the file is added by [`read`]).
#[derive(Debug)]
pub(crate) enum ParseError {
    Xml(roxmltree::Error),
    /// The `index`-th element lacks `attribute` or it does not parse.
    Attribute {
        index: usize,
        attribute: &'static str,
    },
}

/// Which output a file is, and its element, for the errors of [`read`].
#[derive(Debug, Clone, Copy)]
pub(crate) struct Output {
    pub(crate) name: &'static str,
    pub(crate) element: &'static str,
}

/// Reads `path` and parses it with `parse`, naming `output` and the file in any error.
pub(crate) fn read<T>(
    path: &Path,
    output: Output,
    parse: impl FnOnce(&str) -> Result<T, ParseError>,
) -> Result<T, OutputError> {
    let text = std::fs::read_to_string(path).map_err(|source| OutputError::Io {
        output: output.name,
        path: path.to_path_buf(),
        source,
    })?;
    parse(&text).map_err(|e| match e {
        ParseError::Xml(source) => OutputError::Xml {
            output: output.name,
            path: path.to_path_buf(),
            source,
        },
        ParseError::Attribute { index, attribute } => OutputError::Attribute {
            output: output.name,
            path: path.to_path_buf(),
            element: output.element,
            index,
            attribute,
        },
    })
}

/// A finite number, or `None` (SUMO writes `NA` for an undefined value).
pub(crate) fn number(text: &str) -> Option<f64> {
    text.trim().parse::<f64>().ok().filter(|x| x.is_finite())
}
