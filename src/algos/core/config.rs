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
    let base = merged.clone();
    merge_into(&mut merged, table);
    if let Some((key, v)) = first_non_finite(&merged, "") {
        return Err(bad(&key, format!("must be a finite number, got {v}")));
    }
    toml::Value::Table(merged)
        .try_into()
        .map_err(|e: toml::de::Error| {
            let (key, message) = culprit::<C>(&base, table)
                .unwrap_or_else(|| (section.to_string(), e.message().trim().to_string()));
            bad(&key, crate::config_file::friendlier(&message))
        })
}

/// The first float of `t` that is NaN or infinite, as (dotted key, value).
fn first_non_finite(t: &toml::Table, prefix: &str) -> Option<(String, f64)> {
    t.iter().find_map(|(k, v)| {
        let key = if prefix.is_empty() {
            k.clone()
        } else {
            format!("{prefix}.{k}")
        };
        match v {
            toml::Value::Float(x) if !x.is_finite() => Some((key, *x)),
            toml::Value::Table(t) => first_non_finite(t, &key),
            _ => None,
        }
    })
}

/// Every leaf of `t` (a value that is not a table) as (path, value).
fn leaves(t: &toml::Table, prefix: &mut Vec<String>, out: &mut Vec<(Vec<String>, toml::Value)>) {
    for (k, v) in t {
        prefix.push(k.clone());
        match v {
            toml::Value::Table(t) if !t.is_empty() => leaves(t, prefix, out),
            _ => out.push((prefix.clone(), v.clone())),
        }
        prefix.pop();
    }
}

/// The key of `over` that `C` refuses on its own (merged alone into `base`), as (dotted key,
/// serde's message): serde's message for the whole table does not say which key it means. An
/// unknown key is cut at its first unknown part (`pgg.rollout` → `pgg`).
fn culprit<C: DeserializeOwned>(
    base: &toml::Table,
    over: &toml::Table,
) -> Option<(String, String)> {
    let mut all = Vec::new();
    leaves(over, &mut Vec::new(), &mut all);
    all.into_iter().find_map(|(path, value)| {
        let mut single = value;
        for k in path.iter().rev() {
            let mut t = toml::Table::new();
            t.insert(k.clone(), single);
            single = toml::Value::Table(t);
        }
        let toml::Value::Table(single) = single else {
            return None;
        };
        let mut probe = base.clone();
        merge_into(&mut probe, &single);
        let e = toml::Value::Table(probe).try_into::<C>().err()?;
        let message = e.message().trim().to_string();
        let mut key = path.clone();
        if let Some(word) = message
            .strip_prefix("unknown field `")
            .and_then(|r| r.split('`').next())
        {
            if let Some(i) = path.iter().position(|p| p == word) {
                key.truncate(i + 1);
            }
        }
        Some((key.join("."), message))
    })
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
        Some((key, _)) => Err(bad(key, "must be ≥ 1, got 0")),
        None => Ok(()),
    }
}

/// Every value must lie in [0, 1]; the error names the first that does not.
pub fn in_unit_interval(values: &[(&str, f64)]) -> Result<(), AlgoError> {
    match values.iter().find(|(_, v)| !(0.0..=1.0).contains(v)) {
        Some((key, v)) => Err(bad(key, format!("must be in [0, 1], got {v}"))),
        None => Ok(()),
    }
}

/// Every value must be finite and ≥ 0; the error names the first that is not.
pub fn non_negative(values: &[(&str, f64)]) -> Result<(), AlgoError> {
    match values.iter().find(|(_, v)| !(v.is_finite() && *v >= 0.0)) {
        Some((key, v)) => Err(bad(key, format!("must be a finite number ≥ 0, got {v}"))),
        None => Ok(()),
    }
}

/// Every value must be finite and > 0; the error names the first that is not.
pub fn positive(values: &[(&str, f64)]) -> Result<(), AlgoError> {
    match values.iter().find(|(_, v)| !(v.is_finite() && *v > 0.0)) {
        Some((key, v)) => Err(bad(key, format!("must be a finite number > 0, got {v}"))),
        None => Ok(()),
    }
}

/// Every value must be at most `max` (a size whose larger values cannot be held in memory or
/// computed in any reasonable time); the error names the first that is larger.
pub fn at_most(max: usize, values: &[(&str, usize)]) -> Result<(), AlgoError> {
    match values.iter().find(|(_, v)| *v > max) {
        Some((key, v)) => Err(bad(key, format!("must be at most {max}, got {v}"))),
        None => Ok(()),
    }
}
