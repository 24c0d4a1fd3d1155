//! The scenario files shipped in capture/scenarios/, built into the binaries, so the
//! synthetic camera (and the launcher's demo) runs from any directory with nothing
//! beside the executables. The config names them by [`BUILTIN_SCENARIOS`] (a value
//! without `.toml`); anything else is a scenario file.

use std::path::Path;

use crate::scenario::{Scenario, ScenarioError};
pub use shm_config::config::BUILTIN_SCENARIOS;

/// The text of the built-in scenario `name`.
pub fn builtin_text(name: &str) -> Option<&'static str> {
    Some(match name {
        "descent" => include_str!("../scenarios/descent.toml"),
        "hover" => include_str!("../scenarios/hover.toml"),
        "wander" => include_str!("../scenarios/wander.toml"),
        "grid" => include_str!("../scenarios/grid.toml"),
        "faults" => include_str!("../scenarios/faults.toml"),
        _ => return None,
    })
}

/// The scenario `spec` names: a built-in (`descent`, ...) or a scenario file.
pub fn load_scenario(spec: &Path) -> Result<Scenario, ScenarioError> {
    let builtin =
        shm_config::config::builtin_scenario(spec).and_then(|n| Some((n, builtin_text(n)?)));
    match builtin {
        Some((name, text)) => {
            let mut s = Scenario::from_toml_str(text, Path::new("."))?;
            if s.name.is_empty() {
                s.name = name.to_string();
            }
            Ok(s)
        }
        None if spec.extension().is_none_or(|e| e != "toml") && !spec.exists() => {
            // Displays as "scenario: `NAME` is neither ...".
            Err(ScenarioError::Bad {
                key: spec.display().to_string(),
                problem: format!(
                    "is neither a scenario file (*.toml) nor a built-in scenario ({})",
                    BUILTIN_SCENARIOS.join(", ")
                ),
            })
        }
        None => Scenario::load(spec),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_builtin_is_the_shipped_file_of_its_name() {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios");
        for name in BUILTIN_SCENARIOS {
            let text = std::fs::read_to_string(dir.join(format!("{name}.toml"))).unwrap();
            assert_eq!(builtin_text(name), Some(text.as_str()), "{name}");
            let s = load_scenario(Path::new(name)).unwrap();
            assert!(!s.name.is_empty());
        }
        // A file path is read from disk; a name that is neither is an error.
        let file = load_scenario(&dir.join("hover.toml")).unwrap();
        assert_eq!(
            file.frames,
            load_scenario(Path::new("hover")).unwrap().frames
        );
        assert!(load_scenario(Path::new("no-such-scenario")).is_err());
    }
}
