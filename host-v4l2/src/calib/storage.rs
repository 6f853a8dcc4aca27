//! OpenCV FileStorage YAML as OpenCV writes it: `%YAML:1.0` (OpenCV 3/4) or `%YAML 1.2`
//! (OpenCV 5) headers, `!!opencv-matrix` nodes with `rows`, `cols`, `dt`, `data`, and scalars.

use crate::Error;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use yaml_rust2::{Yaml, YamlLoader};

/// A matrix read from a file, row-major.
#[derive(Clone, Debug, PartialEq)]
pub struct Matrix {
    /// Rows.
    pub rows: usize,
    /// Columns.
    pub cols: usize,
    /// `rows * cols` finite values, row-major.
    pub data: Vec<f64>,
}

/// One value of a FileStorage file.
#[derive(Clone, Debug, PartialEq)]
pub enum Value {
    /// A number.
    Scalar(f64),
    /// An `!!opencv-matrix`.
    Matrix(Matrix),
}

/// A value and the file it came from, for error messages.
#[derive(Clone, Debug, PartialEq)]
pub struct Entry {
    /// The value.
    pub value: Value,
    /// The file that gave it.
    pub file: PathBuf,
}

/// The keys of one or more FileStorage files; a later file's key replaces an earlier one.
#[derive(Clone, Debug, Default)]
pub struct Keys(pub BTreeMap<String, Entry>);

impl Keys {
    /// Read `path` and merge its top-level keys in.
    pub fn merge_file(&mut self, path: &Path) -> Result<(), Error> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::file(path, e))?;
        for (key, value) in parse(&text).map_err(|e| Error::file(path, e))? {
            let file = path.to_path_buf();
            self.0.insert(key, Entry { value, file });
        }
        Ok(())
    }

    /// The first of `names` present.
    pub fn get(&self, names: &[&str]) -> Option<(&str, &Entry)> {
        names
            .iter()
            .find_map(|n| self.0.get_key_value(*n).map(|(k, e)| (k.as_str(), e)))
    }
}

/// Parse FileStorage text into its top-level keys (matrices and numbers; other keys, such as
/// strings, are skipped).
pub fn parse(text: &str) -> Result<Vec<(String, Value)>, String> {
    let docs = YamlLoader::load_from_str(&normalise_header(text)).map_err(|e| e.to_string())?;
    let Some(Yaml::Hash(top)) = docs.into_iter().next() else {
        return Err("not a YAML mapping of named values".into());
    };
    let mut out = Vec::new();
    for (k, v) in top {
        let Yaml::String(key) = k else { continue };
        let value = match &v {
            Yaml::Hash(_) if v["data"] != Yaml::BadValue => {
                Value::Matrix(matrix(&v).map_err(|e| format!("{key}: {e}"))?)
            }
            Yaml::Real(_) | Yaml::Integer(_) => {
                Value::Scalar(number(&v).map_err(|e| format!("{key}: {e}"))?)
            }
            _ => continue,
        };
        out.push((key, value));
    }
    Ok(out)
}

/// OpenCV 3/4 write `%YAML:1.0`, which is not a YAML directive, and a directive needs `---`
/// after it, which hand-edited files often lack: give the parser one well-formed header.
fn normalise_header(text: &str) -> String {
    let text = text.trim_start_matches('\u{feff}');
    if !text.starts_with("%YAML") {
        return text.to_string();
    }
    let body = text.split_once('\n').map_or("", |(_, b)| b);
    let body = match body.trim_start().strip_prefix("---") {
        Some(rest) => rest,
        None => body,
    };
    format!(
        "%YAML 1.1\n---{}{body}",
        if body.starts_with('\n') { "" } else { "\n" }
    )
}

fn matrix(node: &Yaml) -> Result<Matrix, String> {
    let dim = |name: &str| -> Result<usize, String> {
        match &node[name] {
            Yaml::Integer(n) if *n > 0 => Ok(*n as usize),
            Yaml::BadValue => Err(format!("matrix has no `{name}`")),
            other => Err(format!(
                "`{name}` is {other:?}, expected a positive integer"
            )),
        }
    };
    let (rows, cols) = (dim("rows")?, dim("cols")?);
    let Yaml::Array(items) = &node["data"] else {
        return Err("`data` is not a list".into());
    };
    let data = items
        .iter()
        .enumerate()
        .map(|(i, v)| number(v).map_err(|e| format!("data[{i}]: {e}")))
        .collect::<Result<Vec<_>, _>>()?;
    if data.len() != rows * cols {
        return Err(format!(
            "{rows}x{cols} matrix has {} data values, expected {}",
            data.len(),
            rows * cols
        ));
    }
    Ok(Matrix { rows, cols, data })
}

fn number(v: &Yaml) -> Result<f64, String> {
    let x = match v {
        Yaml::Integer(n) => *n as f64,
        Yaml::Real(s) => parse_real(s).ok_or_else(|| format!("`{s}` is not a number"))?,
        other => return Err(format!("{other:?} is not a number")),
    };
    if x.is_finite() {
        Ok(x)
    } else {
        Err(format!("{x} is not finite"))
    }
}

fn parse_real(s: &str) -> Option<f64> {
    match s.to_ascii_lowercase().as_str() {
        ".nan" => Some(f64::NAN),
        ".inf" | "+.inf" => Some(f64::INFINITY),
        "-.inf" => Some(f64::NEG_INFINITY),
        t => t.parse().ok(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const OPENCV4: &str = "%YAML:1.0\n---\nimage_width: 64\nM1: !!opencv-matrix\n   rows: 1\n   cols: 2\n   dt: d\n   data: [ 1., -2.5e-3 ]\nname: \"x\"\n";

    #[test]
    fn reads_opencv4_header_matrix_and_scalar() {
        let keys = parse(OPENCV4).unwrap();
        assert_eq!(keys[0], ("image_width".into(), Value::Scalar(64.0)));
        let m = Matrix {
            rows: 1,
            cols: 2,
            data: vec![1.0, -2.5e-3],
        };
        assert_eq!(keys[1], ("M1".into(), Value::Matrix(m)));
        assert_eq!(keys.len(), 2, "the string key is skipped");
    }

    #[test]
    fn headers_with_and_without_document_start() {
        for header in [
            "%YAML:1.0\n---\n",
            "%YAML:1.0\n",
            "%YAML 1.2\n---\n",
            "%YAML 1.2\n",
            "",
        ] {
            let text = format!("{header}a: 1\n");
            assert_eq!(
                parse(&text).unwrap(),
                vec![("a".into(), Value::Scalar(1.0))],
                "{header:?}"
            );
        }
    }

    #[test]
    fn refuses_nan_short_data_and_garbage() {
        let nan = OPENCV4.replace("-2.5e-3", ".NaN");
        assert!(parse(&nan).unwrap_err().contains("M1: data[1]"));
        let short = OPENCV4.replace(", -2.5e-3", "");
        assert!(parse(&short)
            .unwrap_err()
            .contains("has 1 data values, expected 2"));
        assert!(parse("%YAML 1.2\n---\nK1: [1, 2\n").is_err());
        assert!(parse("just text").is_err());
    }
}
