//! Scenario input safety (issue 9): a scenario `name` is one plain file-name
//! component; flags override with their exact types before validation;
//! `--set` knows the optional keys; `scale.agents` too small is reported
//! against itself; long input lines are not echoed whole; an OS error is
//! printed once; a neighbour query spans a bounded number of grid cells.

use std::path::Path;

use skinswarm::scenario::input::{check_name, clip_message, NAME_MAX_BYTES, QUOTE_MAX_CHARS};
use skinswarm::Scenario;

mod common;
use common::{bin, scenario_path as scenario, stderr};

/// `validate` of a scenario text with extra arguments: (exit code, stderr).
fn validate(text: &str, args: &[&str]) -> (i32, String) {
    let tmp = tempfile::tempdir().unwrap();
    let p = tmp.path().join("case.toml");
    std::fs::write(&p, text).unwrap();
    let o = bin().arg("validate").arg(&p).args(args).output().unwrap();
    (o.status.code().unwrap_or(-1), stderr(&o))
}

#[test]
fn names_that_leave_the_output_directory_are_refused_by_validate_and_run() {
    for name in ["..", "../../x", "/abs/path", ".", "a\\\\b", "tab\\there", "nul\\u0000"] {
        let (code, err) = validate(&format!("name = \"{name}\"\n"), &[]);
        assert_eq!(code, 2, "{name}: {err}");
        assert!(err.contains("case.toml:1") && err.contains("`name`") && err.contains("file-name component"), "{err}");
    }
    // `run` refuses before writing anything, in the working directory or elsewhere.
    let tmp = tempfile::tempdir().unwrap();
    let p = tmp.path().join("evil.toml");
    std::fs::write(&p, "name = \"..\"\nsteps = 2\n").unwrap();
    let work = tmp.path().join("work");
    std::fs::create_dir(&work).unwrap();
    let o = bin().current_dir(&work).args(["run", "-q", "--backend", "cpu"]).arg(&p).output().unwrap();
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("`name`"), "{}", stderr(&o));
    assert_eq!(std::fs::read_dir(&work).unwrap().count(), 0, "run wrote into the working directory");
    assert_eq!(std::fs::read_dir(tmp.path()).unwrap().count(), 2, "run wrote next to the scenario");
    // Through --set too.
    let o = bin().args(["validate", "--set", "name=../x"]).arg(scenario("barrier.toml")).output().unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("--set") && stderr(&o).contains("`name`"), "{}", stderr(&o));
}

#[test]
fn the_name_rule_in_detail() {
    assert!(check_name("barrier").is_ok());
    assert!(check_name("run-2 (copy).v3").is_ok());
    assert!(check_name("Schwärme").is_ok());
    assert!(check_name(&"x".repeat(NAME_MAX_BYTES)).is_ok());
    assert!(check_name(&"x".repeat(NAME_MAX_BYTES + 1)).is_err());
    // 51 two-byte characters are 102 bytes: the bound is on bytes, as file systems count.
    assert!(check_name(&"ä".repeat(51)).is_err());
    for bad in ["", ".", "..", "a/b", "/", "a\\b", "a\0b", "a\nb", "\u{7f}", "\u{85}"] {
        assert!(check_name(bad).is_err(), "{bad:?} accepted");
    }
    // A file without `name` takes its stem, which is checked too (a control character here).
    let e = Scenario::from_toml("", Path::new("dir/bad\u{1}.toml"), &[]).unwrap_err().to_string();
    assert!(e.contains("`name`") && e.contains("stem"), "{e}");
}

#[test]
fn steps_and_snapshots_flags_are_validated_together() {
    // The file's steps = 300; --steps 400 makes a snapshot at 350 valid.
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("o");
    let o = bin()
        .args(["run", "-q", "--backend", "cpu", "--steps", "400", "--snapshots", "350", "--scale", "20", "--out"])
        .arg(&out)
        .arg(scenario("barrier.toml"))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(out.join("snapshots/step_000350.csv").exists());
    // A snapshot past --steps is refused, naming the flag.
    let o = bin()
        .args(["run", "-q", "--backend", "cpu", "--steps", "4", "--snapshots", "5", "--out"])
        .arg(tmp.path().join("p"))
        .arg(scenario("barrier.toml"))
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    let err = stderr(&o);
    assert!(
        err.contains("--snapshots (over") && err.contains("`output.snapshots[0]`") && err.contains("[0, 4]"),
        "{err}"
    );
    // --steps 0 names --steps and the range, with no line of the file (the file says 300).
    let o = bin().args(["run", "-q", "--steps", "0"]).arg(scenario("barrier.toml")).output().unwrap();
    assert_eq!(o.status.code(), Some(2));
    let err = stderr(&o);
    assert!(err.contains("--steps (over") && err.contains("barrier.toml): key `steps` = 0"), "{err}");
    assert!(err.contains("[1, 100000000]"), "{err}");
}

#[test]
fn seeds_take_the_whole_u64_range_exactly() {
    let tmp = tempfile::tempdir().unwrap();
    for (flag, value) in [("--seed", u64::MAX), ("--set", (1u64 << 63) + 1)] {
        let out = tmp.path().join(format!("o{value}"));
        let arg = if flag == "--seed" { value.to_string() } else { format!("seed={value}") };
        let o = bin()
            .args(["run", "-q", "--backend", "cpu", "--steps", "2", "--scale", "20", flag, &arg, "--out"])
            .arg(&out)
            .arg(scenario("barrier.toml"))
            .output()
            .unwrap();
        assert!(o.status.success(), "{flag} {arg}: {}", stderr(&o));
        let run: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(out.join("run.json")).unwrap()).unwrap();
        assert_eq!(run["seed"].as_u64(), Some(value));
        assert_eq!(run["scenario"]["seed"].as_u64(), Some(value));
    }
}

#[test]
fn set_accepts_optional_keys_absent_from_the_file() {
    let o = bin()
        .args(["validate", "--print", "--set", "render.camera_center=[5, -2]"])
        .arg(scenario("barrier.toml"))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    let printed: toml::Table = toml::from_str(&String::from_utf8_lossy(&o.stdout)).unwrap();
    let cc = printed["render"]["camera_center"].as_array().unwrap();
    assert_eq!((cc[0].as_float(), cc[1].as_float()), (Some(5.0), Some(-2.0)));
    // Still typed and range-checked.
    let o = bin()
        .args(["validate", "--set", "render.camera_center=[1e9, 0]"])
        .arg(scenario("barrier.toml"))
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("`render.camera_center[0]`"), "{}", stderr(&o));
}

#[test]
fn too_few_agents_to_scale_to_is_reported_against_scale_agents() {
    // barrier: [12, 52, 62] defense + 126 threat = 252. At N = 2 the largest
    // class rounds to 62 * 2 / 252 = 0.49 -> 0; at N = 3 to 0.74 -> 1.
    let (code, err) = validate("", &["--set", "scale.agents=2"]);
    assert_eq!(code, 2);
    assert!(err.contains("`scale.agents` = 2") && err.contains("at least 3"), "{err}");
    let o = bin().args(["validate", "--set", "scale.agents=3"]).arg(scenario("barrier.toml")).output().unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    let o = bin().args(["run", "-q", "--scale", "1"]).arg(scenario("barrier.toml")).output().unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("--scale (over") && stderr(&o).contains("at least 3"), "{}", stderr(&o));
}

#[test]
fn long_and_deeply_nested_lines_are_not_echoed_whole() {
    let long = format!("description = \"{}\" 3\n", "x".repeat(300_000));
    let deep = format!("steps = {}{}\n", "[".repeat(100_000), "]".repeat(100_000));
    let key = format!("{} = 1\n", "k".repeat(100_000));
    for text in [long, deep, key] {
        let (code, err) = validate(&text, &[]);
        assert_eq!(code, 2, "{}", &err[..err.len().min(500)]);
        assert!(err.len() < 2000, "{} bytes of message: {}", err.len(), &err[..500]);
        assert!(err.contains("case.toml") && err.contains("line 1"), "{err}");
    }
    // The window keeps the column the caret points at.
    let msg = format!(
        "TOML parse error at line 1, column 250\n  |\n1 | {}Z{}\n  | {}^\nbad",
        "a".repeat(249),
        "b".repeat(500),
        " ".repeat(249)
    );
    let clipped = clip_message(&msg);
    let lines: Vec<&str> = clipped.lines().collect();
    let quoted = lines[2].strip_prefix("1 | ").unwrap();
    let caret = lines[3].strip_prefix("  | ").unwrap();
    assert_eq!(quoted.chars().count(), QUOTE_MAX_CHARS + 2, "{quoted}"); // the window and two ellipses
    assert_eq!(quoted.chars().nth(caret.find('^').unwrap()), Some('Z'), "{clipped}");
    assert!(clipped.contains("column 250") && clipped.ends_with("bad"), "{clipped}");
}

#[test]
fn a_missing_file_is_reported_once() {
    let o = bin().args(["validate", "no/such/file.toml"]).output().unwrap();
    assert_eq!(o.status.code(), Some(2));
    let err = stderr(&o);
    assert!(err.contains("no/such/file.toml"), "{err}");
    let os = std::fs::read("no/such/file.toml").unwrap_err().to_string();
    assert_eq!(err.matches(&os).count(), 1, "the OS error `{os}` is not printed exactly once: {err}");
}

#[test]
fn a_neighbour_query_spans_at_most_32_cells() {
    // barrier's widest query is rho_threat[2] = 90: a cell of 90 / 32 = 2.8125 is the smallest allowed.
    let (code, err) = validate("[grid]\ncell_size = 2.8\n", &[]);
    assert_eq!(code, 2);
    assert!(err.contains("case.toml:2") && err.contains("`grid.cell_size`") && err.contains("2.8125"), "{err}");
    assert_eq!(validate("[grid]\ncell_size = 2.82\n", &[]).0, 0);
    // Without a cell size, the default cell (the largest perception radius, 11 * 1.2 = 13.2) bounds the radii.
    let (code, err) = validate("[response]\nrho_threat = [14.3, 84, 500]\n", &[]);
    assert_eq!(code, 2);
    assert!(err.contains("`response.rho_threat[2]` = 500") && err.contains("15.625"), "{err}");
}

/// The value just outside one end of a declared range, or None where that end
/// names another field (`(d, 1e6)`) or no whole number lies beyond it.
fn beyond(end: &str, below: bool, int: bool) -> Option<f64> {
    let x: f64 = end.parse().ok()?;
    // f32 resolves 1e-7 relative near these bounds (all within 1e9), and a
    // step of 1e-3 relative (at least 1e-3) is far beyond that rounding.
    let step = if int { 1.0 } else { (x.abs() * 1e-3).max(1e-3) };
    let v = if below { x - step } else { x + step };
    (!(int && v < 0.0)).then_some(v)
}

/// Sets `key` (its first element where it is a list) to `v` in the default
/// scenario's TOML and returns the text and the key the error names.
fn with_value(key: &str, v: toml::Value) -> (String, String) {
    let mut doc = toml::Table::try_from(Scenario::default()).unwrap();
    // The tables left out of written scenarios at their defaults (`[obstacle]`,
    // `[sensing]`, `[network]`), written.
    doc.insert("obstacle".into(), toml::Value::try_from(skinswarm::params::BetaParams::default()).unwrap());
    doc.insert("sensing".into(), toml::Value::try_from(skinswarm::params::SensingParams::default()).unwrap());
    doc.insert("network".into(), toml::Value::try_from(skinswarm::params::NetworkParams::default()).unwrap());
    // A key of an [[obstacles]] table (issue 22): one obstacle of a shape that
    // takes it, its other keys valid.
    if let Some(leaf) = key.strip_prefix("obstacles[].") {
        let shapes = [
            ("disc", "center = [0.0, 0.0]\nradius = 1.0"),
            ("segment", "a = [0.0, 0.0]\nb = [1.0, 0.0]"),
            ("polygon", "vertices = [[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]]"),
            ("box", "min = [0.0, 0.0]\nmax = [1.0, 1.0]"),
        ];
        let (shape, keys) =
            shapes.into_iter().find(|(_, k)| k.lines().any(|l| l.starts_with(&format!("{leaf} ")))).unwrap();
        let mut o: toml::Table = toml::from_str(&format!("shape = \"{shape}\"\n{keys}")).unwrap();
        let mut named = format!("obstacles[0].{leaf}");
        let mut x = o.get_mut(leaf).unwrap();
        while let toml::Value::Array(inner) = x {
            x = &mut inner[0];
            named.push_str("[0]");
        }
        *x = v;
        doc.insert("obstacles".into(), toml::Value::Array(vec![toml::Value::Table(o)]));
        return (toml::to_string(&doc).unwrap(), named);
    }
    let parts: Vec<&str> = key.split('.').collect();
    let mut t = &mut doc;
    for p in &parts[..parts.len() - 1] {
        t = t.get_mut(*p).and_then(toml::Value::as_table_mut).unwrap();
    }
    let leaf = parts[parts.len() - 1];
    let mut named = key.to_string();
    match t.get_mut(leaf) {
        Some(toml::Value::Array(a)) => {
            if a.is_empty() {
                a.push(toml::Value::Integer(0)); // an open-ended list (output.snapshots)
            }
            let mut x = &mut a[0];
            named.push_str("[0]");
            while let toml::Value::Array(inner) = x {
                x = &mut inner[0];
                named.push_str("[0]");
            }
            *x = v;
        }
        Some(x) => *x = v,
        // A key left out of written scenarios at its default (`dim`): a scalar.
        None if key == "dim" => {
            t.insert(leaf.into(), v);
        }
        None => {
            // An option that is absent by default (render.camera_center): a pair.
            t.insert(leaf.into(), toml::Value::Array(vec![v, toml::Value::Float(0.0)]));
            named.push_str("[0]");
        }
    }
    (toml::to_string(&doc).unwrap(), named)
}

/// Every declared range of the generated tables refuses the values just beyond
/// its ends, naming the key (with its index) and the range as the message of
/// the hand-written checks did ("a finite number in (0, 1000000)", "an integer
/// in [0, 50000000]"); the defaults themselves pass.
#[test]
fn every_declared_range_refuses_values_beyond_its_ends() {
    let path = Path::new("case.toml");
    let defaults = toml::to_string(&Scenario::default()).unwrap();
    Scenario::from_toml(&defaults, path, &[]).expect("the defaults validate");
    let mut tried = 0;
    for section in skinswarm::scenario::parameter_sections() {
        for row in section.rows.iter().filter(|r| r.range.starts_with(['[', '('])) {
            let inner = row.range.trim_matches(|c| "[]()".contains(c));
            let Some((lo, hi)) = inner.split_once(", ") else { continue };
            for (end, below) in [(lo, true), (hi, false)] {
                // A real first (None: the end names a field); a whole-number key
                // refuses a real as the wrong type.
                let Some(v) = beyond(end, below, false) else { continue };
                let (text, named) = with_value(&row.key, toml::Value::Float(v));
                let msg = Scenario::from_toml(&text, path, &[]).expect_err(&format!("{} = {v}", row.key)).to_string();
                let (msg, v, kind) = if msg.contains("out of range") {
                    (msg, v, "a finite number in ")
                } else {
                    let Some(v) = beyond(end, below, true) else { continue }; // below 0 in a u32
                    let (text, _) = with_value(&row.key, toml::Value::Integer(v as i64));
                    let msg =
                        Scenario::from_toml(&text, path, &[]).expect_err(&format!("{} = {v}", row.key)).to_string();
                    (msg, v, "an integer in [")
                };
                // The end as the message writes it (f32 or f64 Display: 1e6 as 1000000).
                let shown = if kind.starts_with("an integer") {
                    end.parse::<f64>().unwrap().to_string()
                } else {
                    end.parse::<f32>().unwrap().to_string()
                };
                assert!(
                    msg.contains(&format!("key `{named}`"))
                        && msg.contains("out of range")
                        && msg.contains(kind)
                        && msg.contains(&shown),
                    "{} = {v}: {msg}",
                    row.key
                );
                tried += 1;
            }
        }
    }
    // Two ends of each of the ~80 ranged keys, less the ends that name a field or
    // lie at 0 of a whole number: 149 when written.
    assert!(tried >= 140, "only {tried} range ends tried");
}

#[test]
fn points_of_other_than_dim_components_are_refused_naming_the_key() {
    let barrier = std::fs::read_to_string(scenario("barrier.toml")).unwrap();
    let line = "waypoints = [[295.0, 0.0], [0.0, 0.0]]";
    assert!(barrier.contains(line));
    // Three to five components used to lose the extra ones silently; one is refused too.
    for (bad, k, n) in [
        ("[[295.0, 0.0], [0.0, 0.0], [1.0, 2.0, 3.0]]", 2, 3),
        ("[[295.0, 0.0, 0.0, 0.0], [0.0, 0.0]]", 0, 4),
        ("[[295.0, 0.0], [0.0, 0.0, 1, 2, 3]]", 1, 5),
        ("[[295.0], [0.0, 0.0]]", 0, 1),
    ] {
        let (code, err) = validate(&barrier.replace(line, &format!("waypoints = {bad}")), &[]);
        assert_eq!(code, 2, "{bad}: {err}");
        let want = format!("key `threat.waypoints[{k}]`");
        assert!(err.contains("case.toml:") && err.contains(&want), "{bad}: {err}");
        assert!(
            err.contains(&format!("exactly 2 components [x, y] (a point in the plane, `dim = 2`); this one has {n}")),
            "{err}"
        );
    }
    // A `[[threats]]` group's waypoints, and `--set`, the same.
    let groups = std::fs::read_to_string(scenario("two_fronts.toml")).unwrap();
    let i = groups.find("[[threats]]").unwrap();
    let j = i + groups[i..].find("waypoints = ").unwrap();
    let end = j + groups[j..].find('\n').unwrap();
    let text = format!("{}waypoints = [[1.0, 2.0, 3.0], [0.0, 0.0]]{}", &groups[..j], &groups[end..]);
    let (code, err) = validate(&text, &[]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("key `threats[0].waypoints[0]`") && err.contains("this one has 3"), "{err}");
    let (code, err) = validate(&barrier, &["--set", "threat.waypoints=[[1, 2], [3, 4, 5]]"]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("--set (over") && err.contains("key `threat.waypoints[1]`"), "{err}");
    // Two components pass.
    assert_eq!(validate(&barrier, &["--set", "threat.waypoints=[[1, 2], [3, 4]]"]).0, 0);
    // The defense leader's point, and a point of space where `dim = 3` (and a planar one refused there).
    let (code, err) = validate(&barrier, &["--set", "defense.leader_position=[1, 2, 3]"]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("key `defense.leader_position`") && err.contains("this one has 3"), "{err}");
    let space = barrier
        .replace(line, "waypoints = [[295.0, 0.0, 40.0], [0.0, 0.0, 0.0]]")
        .replace("[threat]", "dim = 3\n[threat]");
    assert_eq!(validate(&space, &[]).0, 0, "{}", validate(&space, &[]).1);
    let (code, err) = validate(&space, &["--set", "threat.waypoints=[[1, 2], [3, 4]]"]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("key `threat.waypoints[0]`") && err.contains("exactly 3 components [x, y, z]"), "{err}");
    let (code, err) = validate(&barrier, &["--set", "dim=4"]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("key `dim`"), "{err}");
}
