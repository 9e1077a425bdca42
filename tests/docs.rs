//! The README's parameter tables are the ones the declarations generate, and
//! the guide's step list is the one the step prints.

use skinswarm::params::decl::markdown;
use skinswarm::scenario::parameter_sections;

fn keys(prefix: &str, t: &toml::Table, out: &mut Vec<String>) {
    for (k, v) in t {
        let key = if prefix.is_empty() { k.clone() } else { format!("{prefix}.{k}") };
        match v {
            toml::Value::Table(sub) => keys(&key, sub, out),
            _ => out.push(key),
        }
    }
}

/// Every key a scenario writes has a row of the generated tables (so no
/// parameter is declared outside `param_table!`).
#[test]
fn every_scenario_key_has_a_generated_row() {
    let table = toml::Table::try_from(skinswarm::Scenario::default()).unwrap();
    let mut all = Vec::new();
    keys("", &table, &mut all);
    assert!(all.len() > 80, "found only {} keys", all.len());
    let rows: Vec<String> = parameter_sections().iter().flat_map(|s| s.rows.iter().map(|r| r.key.clone())).collect();
    let missing: Vec<&String> = all.iter().filter(|k| !rows.contains(k)).collect();
    assert!(missing.is_empty(), "keys without a declared row: {missing:?}");
}

const README_BLESS: &str = "SKINSWARM_BLESS";

/// The README's parameter tables equal the generated text, table by table,
/// between `<!-- params: NAME -->` and `<!-- /params -->`. With
/// `SKINSWARM_BLESS=1` the test rewrites them instead (after a declaration changed).
#[test]
fn readme_parameter_tables_are_the_declared_ones() {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("README.md");
    let mut readme = std::fs::read_to_string(&path).unwrap();
    let bless = std::env::var(README_BLESS).is_ok_and(|v| v == "1");
    let mut stale = Vec::new();
    for s in parameter_sections() {
        let open = format!("<!-- params: {} -->\n", s.table);
        let start =
            readme.find(&open).unwrap_or_else(|| panic!("README.md has no `{}` marker", open.trim())) + open.len();
        let end = readme[start..].find("<!-- /params -->").expect("the end marker") + start;
        let want = markdown(&s);
        if readme[start..end] != want {
            stale.push(s.table.clone());
            readme.replace_range(start..end, &want);
        }
    }
    let markers = readme.matches("<!-- params: ").count();
    assert_eq!(markers, parameter_sections().len(), "a README table marker names no declared table");
    if bless && !stale.is_empty() {
        std::fs::write(&path, &readme).unwrap();
        return;
    }
    assert!(
        stale.is_empty(),
        "README.md's parameter tables {stale:?} differ from the declarations: rerun with {README_BLESS}=1 \
         (`{README_BLESS}=1 cargo test --release --test docs readme_parameter_tables`) and review the diff"
    );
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
