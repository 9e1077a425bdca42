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

/// docs/developing.md shows the step list as `step::describe` prints it.
#[test]
fn developing_md_shows_the_step_list() {
    let doc =
        std::fs::read_to_string(std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("docs/developing.md")).unwrap();
    let start = doc.find("<!-- step-list -->\n```text\n").expect("the step-list marker")
        + "<!-- step-list -->\n```text\n".len();
    let end = doc[start..].find("```\n<!-- /step-list -->").expect("the end marker") + start;
    assert_eq!(&doc[start..end], skinswarm::step::describe(), "update docs/developing.md's step list");
}

/// Every pass of the step names a shader file and a CPU twin file of its name
/// (or its shader's, for the second entry point of a module).
#[test]
fn every_pass_of_the_step_has_its_files() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    for p in skinswarm::step::passes() {
        assert!(
            root.join(format!("shaders/{}.wgsl", p.shader)).exists(),
            "pass {}: no shaders/{}.wgsl",
            p.name,
            p.shader
        );
        let twin = [p.name, p.shader].iter().any(|n| root.join(format!("src/cpu/{n}.rs")).exists());
        assert!(twin, "pass {}: no CPU twin src/cpu/{}.rs", p.name, p.name);
    }
}
