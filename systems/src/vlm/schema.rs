//! The part of JSON Schema the queries' answer schemas use (`type`, `properties`, `required`,
//! `additionalProperties`, `items`, `minItems`, `maxItems`, `enum`, `minimum`, `maximum`),
//! checked on every answer that comes back.

use serde_json::Value;

/// Checks `value` against `schema`; the error names the path of the first violation.
pub fn validate(schema: &Value, value: &Value) -> Result<(), String> {
    check(schema, value, "$")
}

fn check(schema: &Value, v: &Value, path: &str) -> Result<(), String> {
    if let Some(options) = schema.get("enum").and_then(Value::as_array)
        && !options.iter().any(|o| same(o, v))
    {
        return Err(format!(
            "{path}: {v} is not one of {}",
            Value::from(options.clone())
        ));
    }
    match schema.get("type").and_then(Value::as_str) {
        Some("object") => {
            let obj = v.as_object().ok_or(format!("{path}: not an object"))?;
            let props = schema.get("properties").and_then(Value::as_object);
            for name in schema
                .get("required")
                .and_then(Value::as_array)
                .into_iter()
                .flatten()
                .filter_map(Value::as_str)
            {
                if !obj.contains_key(name) {
                    return Err(format!("{path}: \"{name}\" is missing"));
                }
            }
            for (name, item) in obj {
                match props.and_then(|p| p.get(name)) {
                    Some(s) => check(s, item, &format!("{path}.{name}"))?,
                    None if schema.get("additionalProperties") == Some(&Value::Bool(false)) => {
                        return Err(format!("{path}: unexpected \"{name}\""));
                    }
                    None => {}
                }
            }
        }
        Some("array") => {
            let items = v.as_array().ok_or(format!("{path}: not an array"))?;
            let n = items.len() as u64;
            if let Some(min) = schema.get("minItems").and_then(Value::as_u64)
                && n < min
            {
                return Err(format!("{path}: {n} items, at least {min} wanted"));
            }
            if let Some(max) = schema.get("maxItems").and_then(Value::as_u64)
                && n > max
            {
                return Err(format!("{path}: {n} items, at most {max} wanted"));
            }
            if let Some(s) = schema.get("items") {
                for (i, item) in items.iter().enumerate() {
                    check(s, item, &format!("{path}[{i}]"))?;
                }
            }
        }
        Some("number") | Some("integer") => {
            let x = v.as_f64().ok_or(format!("{path}: not a number"))?;
            if let Some(lo) = schema.get("minimum").and_then(Value::as_f64)
                && x < lo
            {
                return Err(format!("{path}: {x} below {lo}"));
            }
            if let Some(hi) = schema.get("maximum").and_then(Value::as_f64)
                && x > hi
            {
                return Err(format!("{path}: {x} above {hi}"));
            }
        }
        Some("string") if !v.is_string() => return Err(format!("{path}: not a string")),
        _ => {}
    }
    Ok(())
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
        let s = json!({"type": "object", "required": ["probs"], "additionalProperties": false,
            "properties": {"probs": {"type": "array", "minItems": 2, "maxItems": 2,
                "items": {"type": "number", "minimum": 0.0, "maximum": 1.0}}}});
        assert!(validate(&s, &json!({"probs": [0.5, 0.5]})).is_ok());
        let e = validate(&s, &json!({"probs": [0.5, 1.5]})).unwrap_err();
        assert!(e.contains("$.probs[1]"), "{e}");
        assert!(validate(&s, &json!({"probs": [0.5]})).is_err());
        assert!(validate(&s, &json!({})).unwrap_err().contains("missing"));
        assert!(validate(&s, &json!({"probs": [0, 1], "x": 1})).is_err());
        let e = json!({"type": "string", "enum": ["yes", "no"]});
        assert!(validate(&e, &json!("maybe")).is_err());
        assert!(validate(&e, &json!("no")).is_ok());
    }
}
