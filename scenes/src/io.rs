//! Reading and writing scene RON files, with errors that name file, line, column and field.

use std::path::{Path, PathBuf};

use crate::model::Scene;
use crate::validate::{SceneProblem, check_model};

/// Why a scene file could not be used.
#[derive(Debug, thiserror::Error)]
pub enum SceneError {
    /// The file could not be read or written.
    #[error("{path}: {error}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The OS error (not a `source`: it is part of this line, not printed again after it).
        error: std::io::Error,
    },
    /// The RON text does not parse into a scene.
    #[error("{path}:{line}:{column}: {field}: {message}")]
    Parse {
        /// The file.
        path: PathBuf,
        /// 1-based line of the error.
        line: usize,
        /// 1-based column of the error.
        column: usize,
        /// Path of the field being read, e.g. `objects[2].category`.
        field: String,
        /// What the parser says.
        message: String,
    },
    /// The scene parses but breaks a rule of the model.
    #[error("{path}: {problem}")]
    Invalid {
        /// The file.
        path: PathBuf,
        /// The rule it breaks.
        problem: SceneProblem,
    },
    /// The scene could not be serialised.
    #[error("{path}: cannot write RON: {message}")]
    Write {
        /// The file.
        path: PathBuf,
        /// What the serialiser says.
        message: String,
    },
}

/// Parses RON text into any serde type; errors carry file, line, column and the field path
/// (`path` only names the source). Scenes, suites, house configs and profiles all use it.
pub fn parse_ron<T: serde::de::DeserializeOwned>(text: &str, path: &Path) -> Result<T, SceneError> {
    parse_ron_seed(text, path, std::marker::PhantomData::<T>)
}

/// [`parse_ron`] through a seed: for reads that depend on what was read before (a suite's
/// strategy parameters, checked by the type the strategy's name registered).
pub fn parse_ron_seed<'de, S: serde::de::DeserializeSeed<'de>>(
    text: &'de str,
    path: &Path,
    seed: S,
) -> Result<S::Value, SceneError> {
    let parse_error = |e: ron::error::SpannedError, field: &str| SceneError::Parse {
        path: path.to_owned(),
        line: e.span.start.line,
        column: e.span.start.col,
        field: field.to_string(),
        message: e.code.to_string(),
    };
    let mut de = ron::Deserializer::from_str(text).map_err(|e| parse_error(e, "(top level)"))?;
    let mut track = serde_path_to_error::Track::new();
    let read = seed.deserialize(serde_path_to_error::Deserializer::new(&mut de, &mut track));
    let value = match read {
        Ok(v) => v,
        Err(e) => {
            let field = track.path().to_string();
            let spanned = de.span_error(e);
            return Err(parse_error(spanned, &field));
        }
    };
    de.end()
        .map_err(|e| parse_error(de.span_error(e), "(after the value)"))?;
    Ok(value)
}

/// Parses scene RON text and checks the model's rules; `path` only names the source in errors.
pub fn parse_scene(text: &str, path: &Path) -> Result<Scene, SceneError> {
    let scene: Scene = parse_ron(text, path)?;
    check_model(&scene).map_err(|problem| SceneError::Invalid {
        path: path.to_owned(),
        problem,
    })?;
    Ok(scene)
}

/// The largest text file ferret reads (bytes): far above any scene or suite, and a stop for
/// `/dev/zero` and the like.
pub const MAX_FILE_BYTES: u64 = 256 << 20;

/// Reads a text file of at most [`MAX_FILE_BYTES`].
pub fn read_text(path: &Path) -> Result<String, SceneError> {
    use std::io::Read;
    let io = |error| SceneError::Io {
        path: path.to_owned(),
        error,
    };
    let mut text = String::new();
    std::fs::File::open(path)
        .map_err(io)?
        .take(MAX_FILE_BYTES + 1)
        .read_to_string(&mut text)
        .map_err(io)?;
    if text.len() as u64 > MAX_FILE_BYTES {
        return Err(io(std::io::Error::other(format!(
            "larger than {} MB; not a scene",
            MAX_FILE_BYTES >> 20
        ))));
    }
    Ok(text)
}

/// Reads and checks a scene RON file.
pub fn load_scene(path: &Path) -> Result<Scene, SceneError> {
    let text = read_text(path)?;
    parse_scene(&text, path)
}

/// Serialises a scene to pretty RON; the same scene always gives the same bytes.
pub fn scene_to_ron(scene: &Scene) -> Result<String, ron::Error> {
    let config = ron::ser::PrettyConfig::new()
        .depth_limit(4)
        .indentor("  ".to_string());
    ron::ser::to_string_pretty(scene, config)
}

/// Writes a scene RON file (whole file, then renamed into place so no reader sees half of it).
pub fn save_scene(scene: &Scene, path: &Path) -> Result<(), SceneError> {
    let text = scene_to_ron(scene).map_err(|e| SceneError::Write {
        path: path.to_owned(),
        message: e.to_string(),
    })?;
    let tmp = path.with_extension("ron.tmp");
    std::fs::write(&tmp, text.as_bytes())
        .and_then(|_| std::fs::rename(&tmp, path))
        .map_err(|error| SceneError::Io {
            path: path.to_owned(),
            error,
        })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> SceneError {
        parse_scene(text, Path::new("broken.ron")).unwrap_err()
    }

    #[test]
    fn unknown_category_names_line_column_and_field() {
        let text = r#"(
  id: "x",
  storeys: [(floor_height: 0.0, ceiling_height: 2.5)],
  rooms: [(id: 1, room_type: Bedroom, polygon: [(0.0, 0.0), (3.0, 0.0), (3.0, 3.0), (0.0, 3.0)])],
  walls: [],
  objects: [
    (id: 2, category: dragon, bounds: (centre: (1.0, 0.4, 1.0), half_extents: (0.3, 0.4, 0.3))),
  ],
)"#;
        match parse(text) {
            SceneError::Parse {
                line,
                column,
                field,
                message,
                ..
            } => {
                assert_eq!(line, 7, "{message}");
                assert!(column > 20, "column {column}");
                assert_eq!(field, "objects[0].category");
                assert!(message.contains("dragon"), "{message}");
            }
            other => panic!("expected a parse error, got {other}"),
        }
    }

    #[test]
    fn missing_field_and_bad_number_are_located() {
        let text = "(\n  id: \"x\",\n  storeys: [(floor_height: 0.0)],\n  rooms: [], walls: [],\n)";
        let e = parse(text);
        let s = e.to_string();
        assert!(s.starts_with("broken.ron:3:"), "{s}");
        assert!(
            s.contains("storeys[0]") && s.contains("ceiling_height"),
            "{s}"
        );

        let text = "(\n  id: \"x\",\n  storeys: [(floor_height: 0.0, ceiling_height: \"high\")],\n  rooms: [], walls: [],\n)";
        let s = parse(text).to_string();
        assert!(
            s.starts_with("broken.ron:3:") && s.contains("storeys[0].ceiling_height"),
            "{s}"
        );
    }

    #[test]
    fn model_rules_are_checked_after_parsing() {
        let text = r#"(id: "x", storeys: [(floor_height: 0.0, ceiling_height: 2.5)],
  rooms: [(id: 1, room_type: Bedroom, storey: 3, polygon: [(0.0, 0.0), (3.0, 0.0), (3.0, 3.0), (0.0, 3.0)])],
  walls: [])"#;
        let s = parse(text).to_string();
        assert!(s.contains("rooms[0]") && s.contains("storey"), "{s}");
    }
}
