//! Every scenario key is documented in the README's parameter table.

fn keys(prefix: &str, t: &toml::Table, out: &mut Vec<String>) {
    for (k, v) in t {
        let key = if prefix.is_empty() { k.clone() } else { format!("{prefix}.{k}") };
        match v {
            toml::Value::Table(sub) => keys(&key, sub, out),
            _ => out.push(key),
        }
    }
}

#[test]
fn every_scenario_key_is_in_the_readme() {
    let readme = std::fs::read_to_string(std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("README.md")).unwrap();
    let table = toml::Table::try_from(skinswarm::Scenario::default()).unwrap();
    let mut all = Vec::new();
    keys("", &table, &mut all);
    assert!(all.len() > 80, "found only {} keys", all.len());
    let missing: Vec<&String> = all.iter().filter(|k| !readme.contains(&format!("| `{k}` |"))).collect();
    assert!(missing.is_empty(), "keys missing from the README's parameter table: {missing:?}");
}
