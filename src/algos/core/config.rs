//! What every algorithm's config shares: a `preset` key that picks the defaults, the table's
//! other keys over them, and checks of the values serde cannot make.

use serde::de::DeserializeOwned;
use serde::Serialize;

use super::AlgoError;

fn bad(key: &str, message: impl Into<String>) -> AlgoError {
    AlgoError::Config {
        key: key.to_string(),
        message: message.into(),
    }
}

/// Parses an algorithm's table (`[maddpg]`, `[trpo]`, …, named `section` in errors): the
/// `preset` key (default `default`) picks the defaults through `of_preset`, every other key
/// overrides them. Unknown keys and wrong types are errors that name the key.
pub fn from_table<C, P>(
    table: &toml::Table,
    section: &str,
    default: P,
    of_preset: fn(P) -> C,
) -> Result<C, AlgoError>
where
    C: Serialize + DeserializeOwned,
    P: DeserializeOwned,
{
    let preset = match table.get("preset") {
        Some(v) => v
            .clone()
            .try_into::<P>()
            .map_err(|e| bad("preset", e.message().trim()))?,
        None => default,
    };
    let mut merged = match toml::Value::try_from(of_preset(preset)) {
        Ok(toml::Value::Table(t)) => t,
        Ok(_) => return Err(bad(section, "the config does not serialise to a table")),
        Err(e) => return Err(bad(section, e.to_string())),
    };
    merge_into(&mut merged, table);
    toml::Value::Table(merged)
        .try_into()
        .map_err(|e: toml::de::Error| bad(section, e.message().trim()))
}

/// Merges `over` into `base` key by key; nested tables (`[smal.pg]`) merge recursively, so a
/// table that names one nested key keeps the preset's others.
pub fn merge_into(base: &mut toml::Table, over: &toml::Table) {
    for (k, v) in over {
        match (base.get_mut(k), v) {
            (Some(toml::Value::Table(b)), toml::Value::Table(o)) => merge_into(b, o),
            _ => {
                base.insert(k.clone(), v.clone());
            }
        }
    }
}

/// Every value must be ≥ 1; the error names the first that is not.
pub fn at_least_one(values: &[(&str, usize)]) -> Result<(), AlgoError> {
    match values.iter().find(|(_, v)| *v == 0) {
        Some((key, _)) => Err(bad(key, "must be ≥ 1")),
        None => Ok(()),
    }
}

/// Every value must lie in [0, 1]; the error names the first that does not.
pub fn in_unit_interval(values: &[(&str, f64)]) -> Result<(), AlgoError> {
    match values.iter().find(|(_, v)| !(0.0..=1.0).contains(v)) {
        Some((key, _)) => Err(bad(key, "must be in [0, 1]")),
        None => Ok(()),
    }
}
