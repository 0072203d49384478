//! Participant information: the fields an experiment asks for
//! (`[participant] fields`), checked when the experiment is read, and the
//! values given for one participant, validated against them.
//!
//! The values are asked after consent (the session's participant fields
//! screen): in the lab typed by the experimenter at a terminal prompt
//! ([`gather`], or given as `--info name=value`), online in the page's form
//! ([`parse_form`]). They are stored in the session sidecar and exported to
//! BIDS `participants.tsv`. A simulated observer supplies them with
//! [`simulated_values`].
//!
//! ```
//! use texsearch::experiment::definition::{FieldKind, ParticipantField};
//! use texsearch::experiment::participant::{parse_value, ParticipantValue};
//! let age = ParticipantField {
//!     name: "age".into(), kind: FieldKind::Integer, min: Some(18.0), max: Some(99.0),
//!     levels: vec![], required: true, description: None, units: Some("year".into()),
//! };
//! assert_eq!(parse_value(&age, "23"), Ok(ParticipantValue::Integer(23)));
//! assert!(parse_value(&age, "7").unwrap_err().contains("18"));
//! ```

use std::collections::BTreeMap;
use std::io::{BufRead, Write};

use serde::{Deserialize, Serialize};

use super::definition::{FieldKind, ParticipantField};

/// At most this many fields.
pub const MAX_FIELDS: usize = 30;
/// A text value is at most this many characters.
pub const MAX_TEXT_CHARS: usize = 200;

/// One participant's values, by field name.
pub type ParticipantInfo = BTreeMap<String, ParticipantValue>;

/// A validated value.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum ParticipantValue {
    /// An integer field's value.
    Integer(i64),
    /// A number field's value.
    Number(f64),
    /// A choice or text field's value.
    Text(String),
}

impl std::fmt::Display for ParticipantValue {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ParticipantValue::Integer(v) => write!(f, "{v}"),
            ParticipantValue::Number(v) => write!(f, "{v}"),
            ParticipantValue::Text(v) => f.write_str(v),
        }
    }
}

/// Checks the field definitions; on error returns the key and the message.
pub fn check_fields(fields: &[ParticipantField]) -> Result<(), (&'static str, String)> {
    let key = "participant.fields";
    if fields.len() > MAX_FIELDS {
        return Err((key, format!("at most {MAX_FIELDS} fields")));
    }
    let mut seen = std::collections::BTreeSet::new();
    for f in fields {
        let valid_name = !f.name.is_empty()
            && f.name.len() <= 40
            && f.name.starts_with(|c: char| c.is_ascii_lowercase())
            && f.name
                .chars()
                .all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || c == '_');
        if !valid_name {
            return Err((
                key,
                format!(
                    "field name {:?}: expected lower-case letters, digits and '_', starting with a letter",
                    f.name
                ),
            ));
        }
        if f.name == "participant_id" || !seen.insert(f.name.as_str()) {
            return Err((
                key,
                format!("field {:?} is listed twice or reserved", f.name),
            ));
        }
        let numeric = matches!(f.kind, FieldKind::Integer | FieldKind::Number);
        if !numeric && (f.min.is_some() || f.max.is_some()) {
            return Err((
                key,
                format!(
                    "field {:?}: min and max are for integer and number fields",
                    f.name
                ),
            ));
        }
        for bound in [f.min, f.max].into_iter().flatten() {
            if !bound.is_finite() {
                return Err((
                    key,
                    format!("field {:?}: min and max must be finite", f.name),
                ));
            }
        }
        if let (Some(lo), Some(hi)) = (f.min, f.max) {
            if lo > hi {
                return Err((key, format!("field {:?}: min {lo} > max {hi}", f.name)));
            }
        }
        match f.kind {
            FieldKind::Choice if f.levels.is_empty() => {
                return Err((key, format!("field {:?}: a choice needs levels", f.name)))
            }
            FieldKind::Choice => {
                let mut levels = std::collections::BTreeSet::new();
                if let Some(bad) = f.levels.iter().find(|l| {
                    l.trim().is_empty() || l.contains(['\t', '\n', '\r']) || !levels.insert(*l)
                }) {
                    return Err((
                        key,
                        format!(
                            "field {:?}: level {bad:?} is empty, repeated or has a tab",
                            f.name
                        ),
                    ));
                }
            }
            _ if !f.levels.is_empty() => {
                return Err((
                    key,
                    format!("field {:?}: levels are for choice fields", f.name),
                ))
            }
            _ => {}
        }
    }
    Ok(())
}

/// The range of a numeric field in words (` from 18 to 99`, ` of at
/// least 0`), empty without bounds.
fn range_words(field: &ParticipantField) -> String {
    match (field.min, field.max) {
        (Some(lo), Some(hi)) => format!(" from {lo} to {hi}"),
        (Some(lo), None) => format!(" of at least {lo}"),
        (None, Some(hi)) => format!(" of at most {hi}"),
        (None, None) => String::new(),
    }
}

/// Parses and validates `text` as a value of `field`; the error says what
/// was expected.
pub fn parse_value(field: &ParticipantField, text: &str) -> Result<ParticipantValue, String> {
    let text = text.trim();
    let range = || range_words(field);
    let in_range =
        |v: f64| field.min.is_none_or(|lo| v >= lo) && field.max.is_none_or(|hi| v <= hi);
    match field.kind {
        FieldKind::Integer => match text.parse::<i64>() {
            Ok(v) if in_range(v as f64) => Ok(ParticipantValue::Integer(v)),
            _ => Err(format!("{:?}: expected a whole number{}", text, range())),
        },
        FieldKind::Number => match text.parse::<f64>() {
            Ok(v) if v.is_finite() && in_range(v) => Ok(ParticipantValue::Number(v)),
            _ => Err(format!("{:?}: expected a number{}", text, range())),
        },
        FieldKind::Choice => field
            .levels
            .iter()
            .find(|l| l.eq_ignore_ascii_case(text))
            .map(|l| ParticipantValue::Text(l.clone()))
            .ok_or_else(|| format!("{:?}: expected one of {}", text, field.levels.join(", "))),
        FieldKind::Text => {
            if text.chars().count() > MAX_TEXT_CHARS || text.chars().any(char::is_control) {
                Err(format!(
                    "expected one line of at most {MAX_TEXT_CHARS} characters"
                ))
            } else {
                Ok(ParticipantValue::Text(text.to_string()))
            }
        }
    }
}

/// Why participant values were refused.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum InfoError {
    /// `--info` without `=`.
    #[error("--info {0:?}: expected name=value")]
    Syntax(String),
    /// A name the experiment does not ask for.
    #[error(
        "--info {name}: the experiment has no participant field {name:?}; its fields are: {fields}"
    )]
    UnknownField {
        /// The name given.
        name: String,
        /// The fields there are.
        fields: String,
    },
    /// A value given twice.
    #[error("--info {0}: given twice")]
    Twice(String),
    /// A bad value.
    #[error("participant field {name}: {message}")]
    Invalid {
        /// The field.
        name: String,
        /// What was expected.
        message: String,
    },
    /// A required field without a value.
    #[error("participant field {0} is required (give --info {0}=...)")]
    Missing(String),
    /// The prompt's input ended before the field was answered.
    #[error("participant field {0}: no answer (end of input)")]
    NoAnswer(String),
    /// The prompt's input or output failed.
    #[error("reading the participant information: {0}")]
    Terminal(String),
}

/// Parses `name=value` pairs (from `--info`) against `fields`. Fields not
/// given are left out; [`check_complete`] says whether required ones are.
pub fn parse_pairs(
    fields: &[ParticipantField],
    pairs: &[String],
) -> Result<ParticipantInfo, InfoError> {
    let mut info = ParticipantInfo::new();
    for pair in pairs {
        let (name, value) = pair
            .split_once('=')
            .ok_or_else(|| InfoError::Syntax(pair.clone()))?;
        let name = name.trim();
        let field =
            fields
                .iter()
                .find(|f| f.name == name)
                .ok_or_else(|| InfoError::UnknownField {
                    name: name.to_string(),
                    fields: if fields.is_empty() {
                        "none".into()
                    } else {
                        fields
                            .iter()
                            .map(|f| f.name.as_str())
                            .collect::<Vec<_>>()
                            .join(", ")
                    },
                })?;
        let value = parse_value(field, value).map_err(|message| InfoError::Invalid {
            name: name.to_string(),
            message,
        })?;
        if info.insert(name.to_string(), value).is_some() {
            return Err(InfoError::Twice(name.to_string()));
        }
    }
    Ok(info)
}

/// Whether every required field has a value.
pub fn check_complete(
    fields: &[ParticipantField],
    info: &ParticipantInfo,
) -> Result<(), InfoError> {
    match fields
        .iter()
        .find(|f| f.required && !info.contains_key(&f.name))
    {
        Some(f) => Err(InfoError::Missing(f.name.clone())),
        None => Ok(()),
    }
}

/// One participant's values: those in `pairs` (`--info name=value`), and
/// the fields not given asked for on `terminal` (answers read from its
/// reader, prompts and refusals written to its writer), a required field
/// until its answer is valid, an optional one skipped with an empty line.
/// Without a terminal only optional fields may be missing.
///
/// # Errors
/// A bad pair ([`parse_pairs`]), a required field left without a value,
/// [`InfoError::NoAnswer`] when the input ends first and
/// [`InfoError::Terminal`] when it cannot be read or written.
pub fn gather(
    fields: &[ParticipantField],
    pairs: &[String],
    terminal: Option<(&mut dyn BufRead, &mut dyn Write)>,
) -> Result<ParticipantInfo, InfoError> {
    let mut info = parse_pairs(fields, pairs)?;
    if let Some((input, output)) = terminal {
        let failed = |e: std::io::Error| InfoError::Terminal(e.to_string());
        let missing: Vec<_> = fields
            .iter()
            .filter(|f| !info.contains_key(&f.name))
            .collect();
        for field in missing {
            loop {
                write!(output, "{}", prompt(field)).map_err(failed)?;
                output.flush().map_err(failed)?;
                let mut line = String::new();
                if input.read_line(&mut line).map_err(failed)? == 0 {
                    return Err(InfoError::NoAnswer(field.name.clone()));
                }
                let line = line.trim_end_matches(['\n', '\r']);
                if line.trim().is_empty() && !field.required {
                    break;
                }
                match parse_value(field, line) {
                    Ok(value) => {
                        info.insert(field.name.clone(), value);
                        break;
                    }
                    Err(message) => writeln!(output, "  {message}").map_err(failed)?,
                }
            }
        }
    }
    check_complete(fields, &info)?;
    Ok(info)
}

/// The prompt line for `field`: its name, description and what it takes
/// (the levels of a choice, the range and units of a number).
#[must_use]
pub fn prompt(field: &ParticipantField) -> String {
    let units = field
        .units
        .as_deref()
        .map_or(String::new(), |u| format!(", {u}"));
    let what = match field.kind {
        FieldKind::Choice => format!("one of {}", field.levels.join("/")),
        FieldKind::Integer => format!("whole number{}{units}", range_words(field)),
        FieldKind::Number => format!("number{}{units}", range_words(field)),
        FieldKind::Text => format!("text, at most {MAX_TEXT_CHARS} characters"),
    };
    let description = field
        .description
        .as_deref()
        .map_or(String::new(), |d| format!(" — {d}"));
    let optional = if field.required {
        ""
    } else {
        ", Enter to skip"
    };
    format!("{}{description} [{what}{optional}]: ", field.name)
}

/// The values typed into the browser's form (by field name; an empty or
/// blank value is not given), validated as `--info` values are.
///
/// # Errors
/// A name that is no field, a value that does not fit its field, or a
/// required field left empty ([`form_message`] words it for the form).
pub fn parse_form(
    fields: &[ParticipantField],
    values: &BTreeMap<String, String>,
) -> Result<ParticipantInfo, InfoError> {
    let pairs: Vec<String> = values
        .iter()
        .filter(|(_, v)| !v.trim().is_empty())
        .map(|(k, v)| format!("{k}={}", v.trim()))
        .collect();
    let info = parse_pairs(fields, &pairs)?;
    check_complete(fields, &info)?;
    Ok(info)
}

/// An [`InfoError`] worded for the form rather than the command line.
#[must_use]
pub fn form_message(e: &InfoError) -> String {
    match e {
        InfoError::Missing(name) => format!("{name}: please give a value"),
        InfoError::UnknownField { name, .. } => format!("{name}: not a field of this study"),
        InfoError::Invalid { name, message } => format!("{name}: {message}"),
        other => other.to_string(),
    }
}

/// Values a simulated observer gives: the midpoint of a numeric range
/// (or 0), the first level of a choice, `simulated` for text.
#[must_use]
pub fn simulated_values(fields: &[ParticipantField]) -> ParticipantInfo {
    fields
        .iter()
        .map(|f| {
            let mid = match (f.min, f.max) {
                (Some(lo), Some(hi)) => (lo + hi) / 2.0,
                (Some(v), None) | (None, Some(v)) => v,
                (None, None) => 0.0,
            };
            let value = match f.kind {
                FieldKind::Integer => ParticipantValue::Integer(
                    // The midpoint rounded up stays within [min, max] for integral bounds.
                    mid.ceil()
                        .clamp(f.min.unwrap_or(f64::MIN), f.max.unwrap_or(f64::MAX))
                        as i64,
                ),
                FieldKind::Number => ParticipantValue::Number(mid),
                FieldKind::Choice => ParticipantValue::Text(f.levels[0].clone()),
                FieldKind::Text => ParticipantValue::Text("simulated".into()),
            };
            (f.name.clone(), value)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn field(name: &str, kind: FieldKind) -> ParticipantField {
        ParticipantField {
            name: name.into(),
            kind,
            min: None,
            max: None,
            levels: vec![],
            required: true,
            description: None,
            units: None,
        }
    }

    #[test]
    fn the_prompt_asks_again_until_valid_and_skips_optional_fields() {
        let mut age = field("age", FieldKind::Integer);
        (age.min, age.max) = (Some(18.0), Some(99.0));
        let mut note = field("note", FieldKind::Text);
        note.required = false;
        let hand = field("hand", FieldKind::Text);
        let fields = [age, note, hand];
        let mut input: &[u8] = b"150\r\n23\n\n";
        let mut output = Vec::new();
        let info = gather(
            &fields,
            &["hand=left".into()],
            Some((&mut input, &mut output)),
        )
        .unwrap();
        assert_eq!(info.len(), 2);
        assert_eq!(info["age"], ParticipantValue::Integer(23));
        assert_eq!(info["hand"], ParticipantValue::Text("left".into()));
        let shown = String::from_utf8(output).unwrap();
        assert_eq!(
            shown.matches("age [whole number from 18 to 99]: ").count(),
            2,
            "{shown}"
        );
        assert!(shown.contains("  \"150\": expected a whole number from 18 to 99\n"));
        assert_eq!(
            shown
                .matches("note [text, at most 200 characters, Enter to skip]: ")
                .count(),
            1
        );
        assert!(!shown.contains("hand"), "a field given is not asked");
    }

    #[test]
    fn the_prompt_names_the_levels_the_range_and_the_units() {
        let mut age = field("age", FieldKind::Integer);
        (age.min, age.max, age.units) = (Some(18.0), Some(99.0), Some("year".into()));
        age.description = Some("Age in years".into());
        assert_eq!(
            prompt(&age),
            "age — Age in years [whole number from 18 to 99, year]: "
        );
        let mut hand = field("handedness", FieldKind::Choice);
        hand.levels = vec!["right".into(), "left".into()];
        assert_eq!(prompt(&hand), "handedness [one of right/left]: ");
        let mut height = field("height", FieldKind::Number);
        height.min = Some(0.5);
        height.required = false;
        assert_eq!(
            prompt(&height),
            "height [number of at least 0.5, Enter to skip]: "
        );
    }

    #[test]
    fn form_values_are_validated_and_worded_for_the_form() {
        let mut age = field("age", FieldKind::Integer);
        (age.min, age.max) = (Some(18.0), Some(99.0));
        let fields = [age];
        let form = |v: &str| BTreeMap::from([("age".to_string(), v.to_string())]);
        assert_eq!(
            parse_form(&fields, &form(" 30 ")).unwrap()["age"],
            ParticipantValue::Integer(30)
        );
        let e = parse_form(&fields, &form("")).unwrap_err();
        assert_eq!(form_message(&e), "age: please give a value");
        let e = parse_form(&fields, &form("7")).unwrap_err();
        assert_eq!(
            form_message(&e),
            "age: \"7\": expected a whole number from 18 to 99"
        );
    }

    #[test]
    fn without_answers_a_required_field_is_refused() {
        let fields = [field("age", FieldKind::Integer)];
        let mut input: &[u8] = b"";
        let mut output = Vec::new();
        let ended = gather(&fields, &[], Some((&mut input, &mut output)));
        assert_eq!(ended, Err(InfoError::NoAnswer("age".into())));
        assert_eq!(
            gather(&fields, &[], None),
            Err(InfoError::Missing("age".into()))
        );
        assert!(gather(&fields, &["age=30".into()], None).is_ok());
    }

    #[test]
    fn values_are_validated_against_their_field() {
        let mut sex = field("sex", FieldKind::Choice);
        sex.levels = vec!["F".into(), "M".into(), "other".into()];
        assert_eq!(
            parse_value(&sex, "f"),
            Ok(ParticipantValue::Text("F".into()))
        );
        assert!(parse_value(&sex, "x").unwrap_err().contains("F, M, other"));
        let mut height = field("height", FieldKind::Number);
        height.min = Some(1.0);
        assert!(parse_value(&height, "0.5").is_err());
        assert!(parse_value(&height, "NaN").is_err());
        assert_eq!(
            parse_value(&height, "1.75"),
            Ok(ParticipantValue::Number(1.75))
        );
        assert!(parse_value(&field("age", FieldKind::Integer), "23.5").is_err());
        assert!(parse_value(&field("note", FieldKind::Text), "a\u{7}b").is_err());
    }

    #[test]
    fn pairs_name_their_field_and_required_fields_are_enforced() {
        let fields = vec![field("age", FieldKind::Integer)];
        let err = parse_pairs(&fields, &["agee=3".into()]).unwrap_err();
        assert!(err.to_string().contains("age"), "{err}");
        assert!(matches!(
            parse_pairs(&fields, &["age".into()]),
            Err(InfoError::Syntax(_))
        ));
        let empty = parse_pairs(&fields, &[]).unwrap();
        assert_eq!(
            check_complete(&fields, &empty),
            Err(InfoError::Missing("age".into()))
        );
        let info = parse_pairs(&fields, &["age= 30".into()]).unwrap();
        assert_eq!(info["age"], ParticipantValue::Integer(30));
    }

    #[test]
    fn bad_field_definitions_are_refused() {
        assert!(check_fields(&[field("Age", FieldKind::Integer)]).is_err());
        assert!(check_fields(&[field("sex", FieldKind::Choice)]).is_err());
        let mut f = field("age", FieldKind::Integer);
        (f.min, f.max) = (Some(10.0), Some(5.0));
        assert!(check_fields(&[f]).is_err());
        let twice = [field("a", FieldKind::Text), field("a", FieldKind::Text)];
        assert!(check_fields(&twice).is_err());
    }

    #[test]
    fn simulated_values_pass_their_own_validation() {
        let mut age = field("age", FieldKind::Integer);
        (age.min, age.max) = (Some(18.0), Some(99.0));
        let mut hand = field("handedness", FieldKind::Choice);
        hand.levels = vec!["right".into(), "left".into()];
        let fields = vec![age, hand, field("note", FieldKind::Text)];
        let info = simulated_values(&fields);
        for f in &fields {
            parse_value(f, &info[&f.name].to_string()).unwrap();
        }
        check_complete(&fields, &info).unwrap();
    }
}
