//! Choosing and loading controller vocabularies for the CLI, and the JSON of what they read.

use anyhow::{Context, Result, bail};
use hmi_reader::vocab::{ScreenFields, Vocabulary};
use serde_json::{Value, json};
use std::path::Path;

/// The vocabularies for `--controller` (auto: every bundled one), each extended with the words
/// of `user` (a vocabulary file, or a cell config with a `[vocabulary]` table).
pub fn load(controller: &str, user: Option<&Path>) -> Result<Vec<Vocabulary>> {
    let mut vocabs = if controller.eq_ignore_ascii_case("auto") {
        Vocabulary::all_bundled().context("loading the bundled vocabularies")?
    } else {
        vec![
            Vocabulary::bundled(controller)
                .map_err(|e| anyhow::anyhow!("--controller {controller:?}: {e}; or use auto"))?,
        ]
    };
    if let Some(p) = user {
        let extra = user_vocabulary(p)?;
        for v in &mut vocabs {
            v.extend(extra.clone());
        }
    }
    Ok(vocabs)
}

fn user_vocabulary(p: &Path) -> Result<Vocabulary> {
    let text = std::fs::read_to_string(p).with_context(|| {
        format!(
            "{}: cannot read the vocabulary file (check the path)",
            p.display()
        )
    })?;
    let value: toml::Table = toml::from_str(&text).with_context(|| {
        format!(
            "{}: not valid TOML; see hmi-reader/vocab/*.toml for the shape",
            p.display()
        )
    })?;
    let origin = p.display().to_string();
    let v = match value.get("vocabulary") {
        Some(t @ toml::Value::Table(_)) => {
            Vocabulary::from_value(t.clone(), &format!("{origin} [vocabulary]"))
        }
        Some(_) => bail!("{origin}: `vocabulary` must be a table ([vocabulary])"),
        None => Vocabulary::from_value(toml::Value::Table(value), &origin),
    };
    Ok(v?)
}

/// `"fields"`: the state, the fields and the line behind each.
pub fn fields_json(f: &ScreenFields) -> Value {
    let mut v = json!({
        "controller": f.controller,
        "execution": f.execution,
        "confidence": (f64::from(f.confidence) * 1000.0).round() / 1000.0,
        "values": f.fields,
        "sources": f.sources,
    });
    if let Some(why) = &f.unknown_because {
        v["unknown_because"] = json!(why);
    }
    if f.ambiguous {
        v["ambiguous"] = json!(true);
    }
    v
}

/// `"gcode"`: the lines read as program blocks, with their parsed words.
pub fn gcode_json(f: &ScreenFields) -> Value {
    json!(
        f.gcode
            .iter()
            .map(|g| json!({
                "line": g.line,
                "text": g.repair.text,
                "score": (f64::from(g.repair.score) * 1000.0).round() / 1000.0,
                "fixes": g.repair.fixes,
                "items": g.repair.block.items,
            }))
            .collect::<Vec<_>>()
    )
}

/// One line for the text output.
pub fn fields_summary(f: &ScreenFields) -> String {
    let values = serde_json::to_string(&f.fields).unwrap_or_default();
    format!(
        "state {} ({}, confidence {:.2}) {values}; {} program blocks",
        f.execution,
        if f.controller.is_empty() {
            "no vocabulary"
        } else {
            &f.controller
        },
        f.confidence,
        f.gcode.len()
    )
}
