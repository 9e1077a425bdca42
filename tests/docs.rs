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
/// docs/developing.md shows the step list as `step::describe` prints it; with
/// the README's bless variable set, the test writes it there (so a new pass
/// needs no hand edit of the guide), otherwise it fails on a stale list.
#[test]
fn developing_md_shows_the_step_list() {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("docs/developing.md");
    let doc = std::fs::read_to_string(&path).unwrap();
    let start = doc.find("<!-- step-list -->\n```text\n").expect("the step-list marker")
        + "<!-- step-list -->\n```text\n".len();
    let end = doc[start..].find("```\n<!-- /step-list -->").expect("the end marker") + start;
    let want = skinswarm::step::describe();
    if doc[start..end] != want && std::env::var(README_BLESS).is_ok_and(|v| v == "1") {
        std::fs::write(&path, format!("{}{want}{}", &doc[..start], &doc[end..])).unwrap();
        return;
    }
    assert_eq!(
        &doc[start..end],
        want,
        "docs/developing.md's step list is stale: rerun with {README_BLESS}=1 (`{README_BLESS}=1 cargo test \
         --release --test docs`) and review the diff"
    );
}

/// Every pass of the step names a shader file and a CPU twin, and both are
/// in the registries build.rs generates from shaders/ and src/cpu/ (so the
/// runners find them); every registered shader is a file of shaders/.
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
        assert!(
            skinswarm::gpu::sources::shader_source(p.shader).is_some(),
            "pass {}: shaders/{}.wgsl has no entry point, so it is not in the shader registry",
            p.name,
            p.shader
        );
        assert!(
            skinswarm::cpu::twins::twin::<glam::Vec2>(p.name).is_some(),
            "pass {0}: no CPU twin `pub fn {0}<V: Model>(s: &mut CpuStep<V>)` in src/cpu/passes.rs or src/cpu/{0}.rs",
            p.name
        );
    }
    assert_eq!(skinswarm::cpu::twins::step_twins::<glam::Vec2>().len(), skinswarm::step::STEP.len());
    for name in skinswarm::gpu::sources::SHADERS {
        assert!(root.join(format!("shaders/{name}.wgsl")).exists(), "registered shader {name} is no file");
    }
    // Every registered twin is a pass of the step (a twin nothing runs is dead code).
    for (name, _) in skinswarm::cpu::twins::twins_in::<glam::Vec2>() {
        assert!(skinswarm::step::passes().any(|p| p.name == name), "CPU twin `{name}` is no pass of STEP");
    }
}

/// A trace point names buffers and is reached once per pass: not inside
/// `Rounds` (it would be recorded once per round on the GPU).
#[test]
fn trace_points_are_outside_rounds() {
    use skinswarm::step::Gpu;
    fn check(gpu: &[Gpu], in_rounds: bool, pass: &str) {
        for g in gpu {
            match g {
                Gpu::Point(point, outs) => {
                    assert!(!in_rounds, "pass {pass}: trace point {point} inside Rounds");
                    assert!(
                        point.starts_with(&format!("{pass}:")),
                        "pass {pass}: point {point} is not `{pass}:<point>`"
                    );
                    assert!(!outs.is_empty(), "pass {pass}: point {point} records nothing");
                }
                Gpu::If(_, inner) => check(inner, in_rounds, pass),
                Gpu::Rounds(_, inner) => check(inner, true, pass),
                _ => {}
            }
        }
    }
    for p in skinswarm::step::passes() {
        check(p.gpu, false, p.name);
    }
}

/// docs/developing.md's "Adding a pass" names the places of a pass: four, and
/// every pass of the step has each (its shader file, its twin in one of the
/// named twin files, its entry in the named list); the guide's example entry
/// sets exactly the fields of `step::Pass`.
#[test]
fn the_guide_names_the_places_of_a_pass() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let read = |p: &str| std::fs::read_to_string(root.join(p)).unwrap_or_else(|e| panic!("{p}: {e}"));
    let doc = read("docs/developing.md");
    let start = doc.find("<!-- add-pass -->\n").expect("the add-pass marker") + "<!-- add-pass -->\n".len();
    let end = doc[start..].find("<!-- /add-pass -->").expect("the end marker") + start;
    // Each line: "- `path` or `path`: what"; the paths are the backquoted parts before the colon.
    let places: Vec<Vec<String>> = doc[start..end]
        .lines()
        .map(|l| {
            let (paths, _) = l.trim_start_matches("- ").split_once(": ").expect("a `path`: what line");
            paths.split('`').skip(1).step_by(2).map(str::to_string).collect()
        })
        .collect();
    assert_eq!(places.len(), 4, "a pass is four places: {places:?}");
    let [shader, twin, entry, params] = &places[..] else { unreachable!() };
    assert_eq!(shader, &["shaders/<pass>.wgsl"]);
    assert!(root.join(&params[0]).exists(), "the parameters' place {} is no file", params[0]);
    let step_rs = read(&entry[0]);
    for p in skinswarm::step::passes() {
        assert!(root.join(shader[0].replace("<pass>", p.shader)).exists(), "pass {}: no shader", p.name);
        let has_twin = twin.iter().any(|f| {
            let path = root.join(f.replace("<pass>", p.name));
            std::fs::read_to_string(path).is_ok_and(|t| {
                // A twin is generic over the space (`<V: Model>`), or planar only.
                let generic = format!("pub fn {}<V: Model>(s: &mut CpuStep", p.name);
                t.contains(&generic) || t.contains(&format!("pub fn {}(s: &mut CpuStep", p.name))
            })
        });
        assert!(has_twin, "pass {}: its twin is in none of {twin:?}", p.name);
        assert!(step_rs.contains(&format!("name: \"{}\"", p.name)), "pass {}: no entry in {}", p.name, entry[0]);
    }
    // The example entry of the walkthrough sets the fields of `Pass`, no more, no fewer.
    let field_names = |text: &str| -> Vec<String> {
        let mut v: Vec<String> = text
            .split([',', '{'])
            .filter_map(|f| f.trim().split_once(':').map(|(k, _)| k.trim().trim_start_matches("pub ").to_string()))
            .filter(|k| !k.is_empty() && k.chars().all(|c| c.is_ascii_lowercase() || c == '_'))
            .collect();
        v.sort();
        v
    };
    let ex = doc.find("`Stage::Pass(Pass {").expect("the guide's example entry");
    let ex_end = doc[ex..].find("})`").expect("its end") + ex;
    let s = step_rs.find("pub struct Pass {").expect("struct Pass");
    let s_end = step_rs[s..].find("\n}").expect("its end") + s;
    let struct_fields: Vec<String> = step_rs[s..s_end]
        .lines()
        .filter_map(|l| l.trim().strip_prefix("pub ").and_then(|f| f.split_once(':')).map(|(k, _)| k.to_string()))
        .collect();
    let mut struct_fields = struct_fields;
    struct_fields.sort();
    assert_eq!(
        field_names(&doc[ex + "`Stage::Pass(Pass ".len()..ex_end]),
        struct_fields,
        "the guide's entry vs step::Pass"
    );
    // The walkthrough (the drag) is four numbered steps and edits no file beyond
    // the four places: every source file it names is one of them (`<pass>` = drag).
    let walk_end = doc[end..].find("The guide's step list above").expect("the walkthrough's end") + end;
    let walk = &doc[end..walk_end];
    let steps = walk.lines().filter(|l| l.split_once(". ").is_some_and(|(n, _)| n.parse::<u32>().is_ok())).count();
    assert_eq!(steps, 4, "the walkthrough's numbered steps");
    let allowed: Vec<String> = places.iter().flatten().map(|p| p.replace("<pass>", "drag")).collect();
    let named: Vec<&str> = walk
        .split('`')
        .skip(1)
        .step_by(2)
        .filter(|w| w.contains('/') && (w.ends_with(".rs") || w.ends_with(".wgsl")) && !w.contains(' '))
        .collect();
    assert!(named.len() >= 4, "the walkthrough names only {named:?}");
    for f in named {
        assert!(
            allowed.iter().any(|a| a == f),
            "the walkthrough edits {f}, which is none of the four places {allowed:?}"
        );
    }
    // Its parameter reaches the kernels from its own line (`=> kernel`), so
    // declaring it takes no other file.
    assert!(walk.contains("ending `=> kernel`"), "step 4 declares the parameter `=> kernel`");
}
