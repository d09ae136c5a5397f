//! The JSON schemas of the answers, as a typed value serialised by serde (sent as the
//! request's `response_format`), and the check of every answer that comes back against it.
//!
//! Only the part of JSON Schema the answers need is modelled (`type`, `properties`, `required`,
//! `additionalProperties`, `items`, `minItems`, `maxItems`, `enum`, `minimum`, `maximum`).
//! The schemas are built per question rather than derived from the answer types (`schemars`):
//! what they constrain is the question's own — the categories asked are the property names, as
//! many probabilities as views, only the offered zoom ratios, one score per drawn marker.

use std::collections::BTreeMap;

use serde::Serialize;
use serde_json::Value;

/// A JSON type.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum JsonType {
    /// A JSON object.
    Object,
    /// A JSON array.
    Array,
    /// A JSON number.
    Number,
    /// A JSON string.
    String,
}

/// A JSON schema.
#[derive(Clone, Debug, PartialEq, Serialize)]
#[serde(rename_all = "camelCase")]
pub struct Schema {
    /// The value's type.
    #[serde(rename = "type")]
    pub json_type: JsonType,
    /// Objects: the schema of each property.
    #[serde(skip_serializing_if = "BTreeMap::is_empty")]
    pub properties: BTreeMap<String, Schema>,
    /// Objects: the properties that must be there, in order.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub required: Vec<String>,
    /// Objects: whether properties beyond `properties` are allowed.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub additional_properties: Option<bool>,
    /// Arrays: the schema of every item.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub items: Option<Box<Schema>>,
    /// Arrays: fewest items.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub min_items: Option<usize>,
    /// Arrays: most items.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub max_items: Option<usize>,
    /// The values allowed.
    #[serde(rename = "enum", skip_serializing_if = "Option::is_none")]
    pub one_of: Option<Vec<Value>>,
    /// Numbers: the least allowed.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub minimum: Option<f64>,
    /// Numbers: the greatest allowed.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub maximum: Option<f64>,
}

impl Schema {
    fn of(json_type: JsonType) -> Schema {
        Schema {
            json_type,
            properties: BTreeMap::new(),
            required: Vec::new(),
            additional_properties: None,
            items: None,
            min_items: None,
            max_items: None,
            one_of: None,
            minimum: None,
            maximum: None,
        }
    }

    /// An object with exactly these properties, all required, in this order.
    pub fn object<K: Into<String>>(properties: impl IntoIterator<Item = (K, Schema)>) -> Schema {
        let mut s = Schema::of(JsonType::Object);
        for (name, schema) in properties {
            let name = name.into();
            s.required.push(name.clone());
            s.properties.insert(name, schema);
        }
        s.additional_properties = Some(false);
        s
    }

    /// An array of `items`, with `len` items (min, max).
    pub fn array(items: Schema, (min, max): (usize, usize)) -> Schema {
        Schema {
            items: Some(Box::new(items)),
            min_items: Some(min),
            max_items: Some(max),
            ..Schema::of(JsonType::Array)
        }
    }

    /// A number in `[lo, hi]`.
    pub fn number_in(lo: f64, hi: f64) -> Schema {
        Schema {
            minimum: Some(lo),
            maximum: Some(hi),
            ..Schema::of(JsonType::Number)
        }
    }

    /// Any number.
    pub fn number() -> Schema {
        Schema::of(JsonType::Number)
    }

    /// One of these numbers.
    pub fn number_of(values: impl IntoIterator<Item = f64>) -> Schema {
        Schema {
            one_of: Some(values.into_iter().map(Value::from).collect()),
            ..Schema::of(JsonType::Number)
        }
    }

    /// Any string.
    pub fn string() -> Schema {
        Schema::of(JsonType::String)
    }

    /// One of these strings.
    pub fn string_of(values: &[&str]) -> Schema {
        Schema {
            one_of: Some(values.iter().map(|&v| Value::from(v)).collect()),
            ..Schema::of(JsonType::String)
        }
    }

    /// The schema as JSON.
    pub fn to_json(&self) -> Value {
        serde_json::to_value(self).expect("a schema is plain data")
    }

    /// Checks `value` against the schema; the error names the path of the first violation.
    pub fn validate(&self, value: &Value) -> Result<(), String> {
        self.check(value, "$")
    }

    fn check(&self, v: &Value, path: &str) -> Result<(), String> {
        if let Some(options) = &self.one_of
            && !options.iter().any(|o| same(o, v))
        {
            return Err(format!(
                "{path}: {v} is not one of {}",
                Value::from(options.clone())
            ));
        }
        match self.json_type {
            JsonType::Object => {
                let obj = v.as_object().ok_or(format!("{path}: not an object"))?;
                if let Some(name) = self.required.iter().find(|n| !obj.contains_key(*n)) {
                    return Err(format!("{path}: \"{name}\" is missing"));
                }
                for (name, item) in obj {
                    match self.properties.get(name) {
                        Some(s) => s.check(item, &format!("{path}.{name}"))?,
                        None if self.additional_properties == Some(false) => {
                            return Err(format!("{path}: unexpected \"{name}\""));
                        }
                        None => {}
                    }
                }
            }
            JsonType::Array => {
                let items = v.as_array().ok_or(format!("{path}: not an array"))?;
                let n = items.len();
                if let Some(min) = self.min_items
                    && n < min
                {
                    return Err(format!("{path}: {n} items, at least {min} wanted"));
                }
                if let Some(max) = self.max_items
                    && n > max
                {
                    return Err(format!("{path}: {n} items, at most {max} wanted"));
                }
                if let Some(s) = &self.items {
                    for (i, item) in items.iter().enumerate() {
                        s.check(item, &format!("{path}[{i}]"))?;
                    }
                }
            }
            JsonType::Number => {
                let x = v.as_f64().ok_or(format!("{path}: not a number"))?;
                if let Some(lo) = self.minimum
                    && x < lo
                {
                    return Err(format!("{path}: {x} below {lo}"));
                }
                if let Some(hi) = self.maximum
                    && x > hi
                {
                    return Err(format!("{path}: {x} above {hi}"));
                }
            }
            JsonType::String if !v.is_string() => return Err(format!("{path}: not a string")),
            JsonType::String => {}
        }
        Ok(())
    }
}

/// JSON equality with numbers compared as floats (1 and 1.0 are the same).
fn same(a: &Value, b: &Value) -> bool {
    match (a.as_f64(), b.as_f64()) {
        (Some(x), Some(y)) => (x - y).abs() < 1e-9,
        _ => a == b,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[test]
    fn violations_are_found_and_named() {
        let s = Schema::object([("probs", Schema::array(Schema::number_in(0.0, 1.0), (2, 2)))]);
        assert!(s.validate(&json!({"probs": [0.5, 0.5]})).is_ok());
        let e = s.validate(&json!({"probs": [0.5, 1.5]})).unwrap_err();
        assert!(e.contains("$.probs[1]"), "{e}");
        assert!(s.validate(&json!({"probs": [0.5]})).is_err());
        assert!(s.validate(&json!({})).unwrap_err().contains("missing"));
        assert!(s.validate(&json!({"probs": [0, 1], "x": 1})).is_err());
        let e = Schema::string_of(&["yes", "no"]);
        assert!(e.validate(&json!("maybe")).is_err());
        assert!(e.validate(&json!("no")).is_ok());
        assert!(Schema::number_of([0.5]).validate(&json!(0.25)).is_err());
    }

    #[test]
    fn the_schema_serialises_as_json_schema() {
        let s = Schema::object([("probs", Schema::array(Schema::number_in(0.0, 1.0), (2, 2)))]);
        assert_eq!(
            s.to_json(),
            json!({"type": "object", "required": ["probs"], "additionalProperties": false,
                "properties": {"probs": {"type": "array", "minItems": 2, "maxItems": 2,
                    "items": {"type": "number", "minimum": 0.0, "maximum": 1.0}}}})
        );
    }
}
