//! The README's text of the declared parameters: numbers, ranges and defaults
//! as the tables show them, and a table's markdown (used by [`param_table!`]'s
//! `sections` and by tests/docs.rs).

use serde::Serialize;

use super::{Hi, Lo, Section};

/// A number as the tables show it: `5e7` for 50000000, `0.1`, `18`.
pub fn short(x: f64) -> String {
    if x == x.trunc() && x.abs() >= 1e4 {
        let e = x.abs().log10().floor();
        let m = x / 10f64.powf(e);
        if m == m.trunc() {
            return format!("{m}e{e}");
        }
    }
    format!("{x}")
}

/// A bound of a range: the field it names (`t.d` -> `d`), or its value.
pub fn bound_text(text: &str, value: f64) -> String {
    let is_ref = text.contains('.')
        && text.chars().all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '.')
        && text.starts_with(|c: char| c.is_ascii_alphabetic());
    if is_ref {
        text.rsplit('.').next().unwrap_or(text).to_string()
    } else {
        short(value)
    }
}

/// The range text of a `real` range.
pub fn real_text(lo: Lo, lo_text: &str, hi: Hi, hi_text: &str) -> String {
    // Through the f32's own shortest form, so that 0.1 shows as 0.1.
    let num = |v: f32| v.to_string().parse::<f64>().unwrap_or(v as f64);
    let ((l, a), (h, b)) = (lo.bracket(), hi.bracket());
    format!("{l}{}, {}{h}", bound_text(lo_text, num(a)), bound_text(hi_text, num(b)))
}

/// A default as the tables show it (TOML's form: `[12, 52, 62]`, `"own"`,
/// `true`, `1.2`), or `absent` for an option that is not set.
pub fn show_default<T: Serialize>(v: &T) -> String {
    // serde_json writes an f32 in its shortest form (1.2, not 1.2000000476837158).
    let text = serde_json::to_string(v).unwrap_or_default();
    match serde_json::from_str::<serde_json::Value>(&text) {
        Ok(serde_json::Value::Null) => "absent".into(),
        Ok(value) => format!("`{}`", show_value(&value)),
        Err(_) => text,
    }
}

fn show_value(v: &serde_json::Value) -> String {
    use serde_json::Value;
    match v {
        Value::Null => "absent".into(),
        Value::Bool(b) => b.to_string(),
        Value::Number(n) => {
            n.as_u64().map(|u| u.to_string()).unwrap_or_else(|| format!("{}", n.as_f64().unwrap_or(0.0)))
        }
        Value::String(s) => format!("{s:?}"),
        Value::Array(a) => format!("[{}]", a.iter().map(show_value).collect::<Vec<_>>().join(", ")),
        Value::Object(o) => {
            format!(
                "{{ {} }}",
                o.iter().map(|(k, v)| format!("{k} = {}", show_value(v))).collect::<Vec<_>>().join(", ")
            )
        }
    }
}

/// The markdown of one section's table (header, separator, a line per row).
pub fn markdown(section: &Section) -> String {
    let mut s = String::from("| key | default | range | unit | source | meaning |\n|---|---|---|---|---|---|\n");
    for r in &section.rows {
        s.push_str(&format!(
            "| `{}` | {} | {} | {} | {} | {} |\n",
            r.key,
            r.default,
            r.range,
            r.unit,
            r.source.as_str(),
            r.meaning
        ));
    }
    s
}
