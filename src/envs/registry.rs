//! Env names on the command line, and building an env from a name (or a model path) and an
//! optional TOML config.

use super::generic::Generic;
use super::multiant::{MultiAnt, MultiAntConfig};
use super::multiwalker::{MultiWalker, MultiWalkerConfig};
use super::waterworld::{Waterworld, WaterworldConfig};
use super::{EnvError, MultiAgentEnv, Result};
use serde::de::DeserializeOwned;

/// The paper's environments, by command-line name.
pub const ALL_ENVS: [&str; 3] = ["waterworld", "multiwalker", "multiant"];

/// Parses an env config from TOML text: unknown keys, wrong types and bad values are errors
/// naming the key.
pub fn parse_config<T: DeserializeOwned + Default>(text: Option<&str>) -> Result<T> {
    let Some(text) = text else {
        return Ok(T::default());
    };
    toml::from_str(text).map_err(|e| {
        let message = e.message().to_string();
        // an unknown key is named in backticks; any other error (a wrong type, an unknown
        // variant, whose backticks hold the value) is located by its span: the key of that line
        let backticked = || message.split('`').nth(1).map(str::to_string);
        let spanned = || {
            e.span().map(|s| {
                let line = text[..s.start].rsplit('\n').next().unwrap_or("");
                let rest = &text[s.start - line.len()..];
                rest.split(['=', '\n'])
                    .next()
                    .unwrap_or("")
                    .trim()
                    .to_string()
            })
        };
        let key = if message.starts_with("unknown field") {
            backticked().or_else(spanned)
        } else {
            spanned().or_else(backticked)
        }
        .filter(|k| !k.is_empty())
        .unwrap_or_else(|| "config".into());
        EnvError::Config { key, message }
    })
}

/// Whether `name` looks like a model file rather than an env name.
pub fn is_model_path(name: &str) -> bool {
    let lower = name.to_ascii_lowercase();
    lower.ends_with(".xml") || lower.ends_with(".urdf") || name.contains('/')
}

/// Builds an env: one of [`ALL_ENVS`] with its config (TOML text of the env's table), or the
/// generic robot env when `name` is a path to a model file (its options live in the sidecar).
pub fn make(name: &str, config: Option<&str>) -> Result<Box<dyn MultiAgentEnv>> {
    match name {
        "waterworld" => {
            let cfg = match config {
                Some(text) => WaterworldConfig::from_toml(text)?,
                None => WaterworldConfig::default(),
            };
            Ok(Box::new(Waterworld::new(cfg)?))
        }
        "multiwalker" => {
            let cfg = match config {
                Some(text) => MultiWalkerConfig::from_toml(text)?,
                None => MultiWalkerConfig::default(),
            };
            Ok(Box::new(MultiWalker::new(cfg)?))
        }
        "multiant" => Ok(Box::new(MultiAnt::new(parse_config::<MultiAntConfig>(
            config,
        )?)?)),
        // the tiny envs of the learning tests (not part of ALL_ENVS)
        "signal" => Ok(Box::new(super::fast::Fast::signal(parse_config(config)?)?)),
        "share" => Ok(Box::new(super::fast::Fast::share(parse_config(config)?)?)),
        _ if is_model_path(name) => {
            if config.is_some_and(|c| !c.trim().is_empty()) {
                return Err(EnvError::Config {
                    key: "env".into(),
                    message: format!(
                        "a generic robot takes its options from {}, not from the config",
                        crate::models::sidecar_path(std::path::Path::new(name)).display()
                    ),
                });
            }
            Ok(Box::new(Generic::open(name)?))
        }
        _ => Err(EnvError::UnknownEnv {
            name: name.into(),
            valid: ALL_ENVS.join(", "),
        }),
    }
}
