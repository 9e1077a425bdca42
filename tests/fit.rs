//! Overlays, `fit` (a tiny budget), `reproduce` (one seed) and the TDT readings,
//! through the command line. Small scenarios and few steps: seconds in all.

use std::path::{Path, PathBuf};

mod common;
use common::{bin, stderr};

fn scenarios() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios")
}

fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

fn print_resolved(args: &[&str]) -> toml::Table {
    let o = bin().arg("validate").args(args).arg("--print").output().unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    toml::from_str(&String::from_utf8_lossy(&o.stdout)).unwrap()
}

#[test]
fn overlays_merge_in_order_under_set() {
    let tmp = tempfile::tempdir().unwrap();
    let a = write(tmp.path(), "a.toml", "[defense]\nv_max = 5.0\n[skin]\nxi_base = 0.1\n");
    let b = write(tmp.path(), "b.toml", "[defense]\nv_max = 6.0\n");
    let barrier = scenarios().join("barrier.toml");
    let (bs, a_s, b_s) = (barrier.to_str().unwrap(), a.to_str().unwrap(), b.to_str().unwrap());
    let t = print_resolved(&[bs, "--overlay", a_s, "--overlay", b_s]);
    // The later overlay wins, the earlier one's other keys stay, the file's own keys stay.
    assert_eq!(t["defense"]["v_max"].as_float(), Some(6.0));
    assert_eq!(t["skin"]["xi_base"].as_float().map(|x| x as f32), Some(0.1));
    assert_eq!(t["output"]["snapshots"].as_array().unwrap().len(), 6);
    assert_eq!(t["defense"]["a"].as_float(), Some(4.0));
    // --set applies after the overlays.
    let t = print_resolved(&[bs, "--overlay", a_s, "--set", "defense.v_max=7"]);
    assert_eq!(t["defense"]["v_max"].as_float(), Some(7.0));
}

#[test]
fn a_bad_overlay_is_named_with_its_line() {
    let tmp = tempfile::tempdir().unwrap();
    let bad = write(tmp.path(), "bad.toml", "# comment\n[defense]\nv_max = -3.0\n");
    let o = bin().arg("validate").arg(scenarios().join("barrier.toml")).arg("--overlay").arg(&bad).output().unwrap();
    assert_eq!(o.status.code(), Some(2));
    let e = stderr(&o);
    assert!(e.contains("bad.toml:3") && e.contains("defense.v_max") && e.contains("[0, 1000000)"), "{e}");
    let unknown = write(tmp.path(), "unknown.toml", "[defense]\nvmax = 3.0\n");
    let o =
        bin().arg("validate").arg(scenarios().join("barrier.toml")).arg("--overlay").arg(&unknown).output().unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("unknown.toml") && stderr(&o).contains("vmax"), "{}", stderr(&o));
}

#[test]
fn target_loss_is_the_squared_distance_in_tolerances() {
    use skinswarm::experiment::{StatSpec, Statistic};
    use skinswarm::fit::TargetSpec;
    let of = StatSpec::of("e", Statistic::Ct);
    let band = TargetSpec {
        name: "t".into(),
        of: of.clone(),
        value: None,
        band: Some([42.0, 80.0]),
        tolerance: Some(10.0),
        weight: 2.0,
    };
    // Inside the band nothing; 20 steps above it is 2 tolerances: 2 * 2^2.
    assert_eq!(band.loss(60.0), 0.0);
    assert!((band.loss(100.0) - 8.0).abs() < 1e-12);
    assert!((band.loss(37.0) - 2.0 * 0.25).abs() < 1e-12);
    // A value with the default tolerance, 5 % of it: 0.99 is 0.09 = 2 tolerances from 0.9.
    let value = TargetSpec { name: "v".into(), of, value: Some(0.9), band: None, tolerance: None, weight: 1.0 };
    assert!((value.loss(0.99) - 4.0).abs() < 1e-9);
}

const TINY_FIT: &str = r#"
budget = { evaluations = 5 }
initial_step = 0.4

[[parameter]]
keys = ["defense.v_max"]
min = 2.0
max = 10.0
scale = "log"
start = 10.0

[[experiment]]
name = "layer"
scenario = "LAYERING"
seeds = [1, 2]
overrides = ["steps=40", "output.snapshots=[]"]

[[target]]
name = "ct"
of = { experiment = "layer", statistic = "ct" }
band = [24.0, 30.0]
tolerance = 3.0
"#;

#[test]
fn a_tiny_fit_writes_every_evaluation_and_an_overlay_of_its_best() {
    let tmp = tempfile::tempdir().unwrap();
    let layering = scenarios().join("layering.toml");
    let fit = write(tmp.path(), "tiny.toml", &TINY_FIT.replace("LAYERING", layering.to_str().unwrap()));
    let out = tmp.path().join("out");
    let o = bin().arg("fit").arg(&fit).arg("--out").arg(&out).arg("-q").output().unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    for f in ["fit.csv", "best.toml", "fit.json", "fit_convergence.png"] {
        assert!(out.join(f).is_file(), "{f} missing");
    }
    let csv = std::fs::read_to_string(out.join("fit.csv")).unwrap();
    let mut lines = csv.lines();
    assert_eq!(lines.next(), Some("eval,defense.v_max,ct,loss,seconds,invalid"));
    let rows: Vec<Vec<f64>> = lines.map(|l| l.split(',').take(4).map(|x| x.parse().unwrap()).collect()).collect();
    assert_eq!(rows.len(), 5, "the budget is 5 evaluations");
    // The first evaluation is the start (v_max 10; CT 15 at the default speed per docs/model.md,
    // and within a step of it over these seeds); every loss is the band distance in tolerances, squared.
    assert_eq!(rows[0][1], 10.0);
    assert!((rows[0][2] - 15.0).abs() <= 1.0, "CT at v_max 10: {}", rows[0][2]);
    for r in &rows {
        let d = (24.0 - r[2]).max(r[2] - 30.0).max(0.0);
        assert!((r[3] - (d / 3.0).powi(2)).abs() < 1e-4, "row {r:?}");
    }
    // A slower defense takes longer to reach its rings, so the fit moves v_max down.
    let best = rows.iter().min_by(|a, b| a[3].total_cmp(&b[3])).unwrap();
    assert!(best[1] < 10.0 && best[3] < rows[0][3], "best {best:?} start {:?}", rows[0]);
    // best.toml's header names the command by the binary's file name, not the path it ran from.
    let best_toml = std::fs::read_to_string(out.join("best.toml")).unwrap();
    assert!(best_toml.lines().any(|l| l.starts_with("# Command: skinswarm fit ")), "{best_toml}");
    // best.toml is an overlay holding the best evaluation's value.
    let t = print_resolved(&[layering.to_str().unwrap(), "--overlay", out.join("best.toml").to_str().unwrap()]);
    assert_eq!(t["defense"]["v_max"].as_float().map(|x| x as f32), Some(best[1] as f32));
    let m: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("fit.json")).unwrap()).unwrap();
    assert_eq!(m["evaluations"], 5);
    assert_eq!(m["stop"], "evaluations");
    assert_eq!(m["experiments"][0]["seeds"], serde_json::json!([1, 2]));
}

#[test]
fn reproduce_writes_a_row_per_claim_for_both_sets() {
    let tmp = tempfile::tempdir().unwrap();
    let overlay = write(tmp.path(), "o.toml", "[defense]\nv_max = 5.0\n");
    let out = tmp.path().join("rep");
    let o = bin()
        .args(["reproduce", "--seeds", "1", "--scenarios"])
        .arg(scenarios())
        .arg("--out")
        .arg(&out)
        .arg("--overlay")
        .arg(&overlay)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    let md = std::fs::read_to_string(out.join("REPRODUCTION.md")).unwrap();
    let rows: Vec<&str> = md.lines().filter(|l| l.starts_with("| ") && !l.starts_with("| figure")).collect();
    assert_eq!(rows.len(), 38, "{md}");
    assert!(md.contains("| defaults | in band | fitted | in band |"));
    // Simulation 3 keeps the core clean with the defaults (docs/model.md): DSR 1 throughout.
    let dsr = rows.iter().find(|l| l.contains("DSR 100 %")).unwrap();
    assert!(dsr.contains("| 1.000 +- 0.000 | yes |"), "{dsr}");
    for set in ["defaults", "fitted"] {
        for f in ["fig3_robustness.png", "fig6_defense.png", "fig8_symmetry.png"] {
            assert!(out.join(set).join(f).is_file(), "{set}/{f}");
        }
    }
}

fn tdt_column(dir: &Path, reading: Option<&str>) -> Vec<f64> {
    let mut c = bin();
    c.arg("run").arg(scenarios().join("barrier.toml")).args(["--backend", "cpu", "-q", "--out"]).arg(dir);
    if let Some(r) = reading {
        c.arg("--set").arg(format!("metrics.tdt_reading={r}"));
    }
    let o = c.output().unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    let csv = std::fs::read_to_string(dir.join("metrics.csv")).unwrap();
    let col = csv.lines().next().unwrap().split(',').position(|h| h == "tdt").unwrap();
    csv.lines().skip(1).map(|l| l.split(',').nth(col).unwrap().parse().unwrap()).collect()
}

#[test]
fn tdt_readings() {
    let tmp = tempfile::tempdir().unwrap();
    let default = tdt_column(&tmp.path().join("d"), None);
    let group = tdt_column(&tmp.path().join("g"), Some("group_count"));
    assert_eq!(default, group, "the default reading is the group count");
    let agent = tdt_column(&tmp.path().join("a"), Some("agent_mean_count"));
    let interval = tdt_column(&tmp.path().join("i"), Some("group_interval"));
    // Counts never decrease, and a mean of per-agent counts is at most the steps so far.
    for (t, w) in agent.windows(2).enumerate() {
        assert!(w[1] >= w[0] && w[1] <= (t + 2) as f64, "step {}: {w:?}", t + 2);
    }
    // The interval reading is 0 until the group has turned twice.
    for (g, i) in group.iter().zip(&interval) {
        if *g < 2.0 {
            assert_eq!(*i, 0.0);
        }
    }
}

#[test]
fn the_claims_have_stable_unique_ids_and_patterns_select_them() {
    use skinswarm::claims::{all, select};
    let claims = all(300);
    // The report's 38 claims (docs/reproduction.md), each with its own id.
    assert_eq!(claims.len(), 38);
    let mut ids: Vec<&str> = claims.iter().map(|c| c.id.as_str()).collect();
    ids.sort_unstable();
    ids.dedup();
    assert_eq!(ids.len(), 38, "duplicate claim ids");
    let file = Path::new("f.toml");
    let pick = |p: &[&str]| {
        let p: Vec<String> = p.iter().map(|s| s.to_string()).collect();
        select(&claims, &p, file, "claims.targets").map(|v| v.iter().map(|c| c.id.clone()).collect::<Vec<_>>())
    };
    // Figure 3a: LQI and CT at three shifts, the ordering, and the three rows at +1 and +2.
    assert_eq!(pick(&["fig3a.*"]).unwrap().len(), 10);
    assert_eq!(pick(&["fig3b.*"]).unwrap().len(), 10);
    assert_eq!(pick(&["sim3.tdt.*"]).unwrap().len(), 3);
    // A claim named twice is selected once; an exact id is exact.
    assert_eq!(pick(&["sim3.dsr", "sim3.*"]).unwrap().len(), 7);
    assert_eq!(pick(&["fig2.ct"]).unwrap(), vec!["fig2.ct".to_string()]);
    // A pattern that matches nothing names the key and lists the ids.
    let e = pick(&["fig9.*"]).unwrap_err().to_string();
    assert!(e.contains("claims.targets") && e.contains("fig9.*") && e.contains("sim5.drur"), "{e}");
}

#[test]
fn the_feasibility_rule_puts_every_feasible_point_first() {
    use skinswarm::claims::all;
    use skinswarm::fit::{score, Measure, Objective, Role, INFEASIBLE_LOSS};
    let claims = all(300);
    let get = |id: &str| claims.iter().find(|c| c.id == id).unwrap().clone();
    let obj =
        |id: &str, role, miss_cost| Objective { name: id.into(), role, measure: Measure::Claim(get(id)), miss_cost };
    // Target: CT at delta_d = 0 in [42, 80], tolerance 10, 5 for missing it. Constraint: DSR = 1, tolerance 0.01.
    let objs = [obj("fig3a.ct.d0", Role::Target, 5.0), obj("sim3.dsr", Role::Constraint, 0.0)];
    // Feasible: the target's loss alone, (42 - 12) / 10 squared = 9, plus 5 for missing its band.
    assert!((score(&objs, &[12.0, 1.0]) - 14.0).abs() < 1e-12);
    assert_eq!(score(&objs, &[42.0, 1.0]), 0.0);
    // A feasible point far from the target still beats an infeasible one that meets it.
    let far = score(&objs, &[1000.0, 1.0]);
    let broken = score(&objs, &[60.0, 0.99]);
    assert!(far < broken, "{far} {broken}");
    // Infeasible: the offset plus the violation, (1 - 0.98) / 0.01 squared = 4, whatever the target.
    assert!((score(&objs, &[60.0, 0.98]) - (INFEASIBLE_LOSS + 4.0)).abs() < 1e-6);
    assert!((score(&objs, &[12.0, 0.98]) - (INFEASIBLE_LOSS + 4.0)).abs() < 1e-6);
    // Nearer to keeping the constraint is better among infeasible points.
    assert!(score(&objs, &[60.0, 0.99]) < score(&objs, &[60.0, 0.98]));
}

/// A fit of two of the report's claims: figure 2's CT as the target, the outer
/// ring's radius as a constraint, one seed, the shipped scenarios.
fn claims_fit(dir: &Path, extra: &str) -> PathBuf {
    let text = format!(
        r#"
budget = {{ evaluations = 6 }}
initial_step = 0.5

[[parameter]]
keys = ["defense.v_max"]
min = 1.0
max = 10.0
scale = "log"
start = 10.0

[claims]
seeds = 1
scenarios = "{}"
targets = ["fig2.ct"]
constraints = ["fig2.radius.outer"]
{extra}"#,
        scenarios().display()
    );
    write(dir, "claims_fit.toml", &text)
}

#[test]
fn a_fit_of_claims_scores_targets_and_keeps_constraints() {
    let tmp = tempfile::tempdir().unwrap();
    let fit = claims_fit(tmp.path(), "");
    let out = tmp.path().join("out");
    let o = bin().arg("fit").arg(&fit).arg("--out").arg(&out).arg("-q").output().unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    let csv = std::fs::read_to_string(out.join("fit.csv")).unwrap();
    let mut lines = csv.lines();
    assert_eq!(lines.next(), Some("eval,defense.v_max,fig2.ct,fig2.radius.outer,loss,feasible,seconds,invalid"));
    let rows: Vec<Vec<String>> = lines.map(|l| l.split(',').map(String::from).collect()).collect();
    assert_eq!(rows.len(), 6);
    let mut feasible = 0;
    for r in &rows {
        let (ct, outer, loss) =
            (r[2].parse::<f64>().unwrap(), r[3].parse::<f64>().unwrap(), r[4].parse::<f64>().unwrap());
        // The claims' bands and tolerances (src/claims.rs): CT >= 31, tolerance 10; outer ring 32-38, tolerance 3.
        let ok = (32.0..=38.0).contains(&outer);
        assert_eq!(r[5], ok.to_string(), "row {r:?}");
        let want = if ok {
            // The default miss_cost, 10, for a target claim outside its band.
            ((31.0 - ct).max(0.0) / 10.0).powi(2) + if ct >= 31.0 { 0.0 } else { 10.0 }
        } else {
            let d = (32.0 - outer).max(outer - 38.0);
            1e6 + (d / 3.0).powi(2)
        };
        assert!((loss - want).abs() < 1e-3 * want.max(1.0), "row {r:?}: want {want}");
        feasible += ok as usize;
    }
    assert!(feasible > 0, "no feasible point: {csv}");
    // The overlay's header marks the constraint.
    let best = std::fs::read_to_string(out.join("best.toml")).unwrap();
    assert!(best.contains("fig2.radius.outer") && best.contains("(constraint)"), "{best}");
    let m: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("fit.json")).unwrap()).unwrap();
    assert_eq!(m["fit"]["claims"]["constraints"][0], "fig2.radius.outer");
}

#[test]
fn a_claim_that_is_target_and_constraint_or_unknown_is_refused() {
    let tmp = tempfile::tempdir().unwrap();
    let fit = claims_fit(tmp.path(), "");
    let text = std::fs::read_to_string(&fit)
        .unwrap()
        .replace("constraints = [\"fig2.radius.outer\"]", "constraints = [\"fig2.*\"]");
    std::fs::write(&fit, text).unwrap();
    let o = bin().arg("fit").arg(&fit).arg("--out").arg(tmp.path().join("o")).output().unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("claims.constraints") && stderr(&o).contains("fig2.ct"), "{}", stderr(&o));
    let text = std::fs::read_to_string(&fit).unwrap().replace("constraints = [\"fig2.*\"]", "constraints = [\"sim9\"]");
    std::fs::write(&fit, text).unwrap();
    let o = bin().arg("fit").arg(&fit).arg("--out").arg(tmp.path().join("o")).output().unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("sim9") && stderr(&o).contains("claim id"), "{}", stderr(&o));
}

#[test]
fn reach_searches_each_missed_claim_alone_and_reproduce_reports_it() {
    let tmp = tempfile::tempdir().unwrap();
    // Figure 2's CT > 30 is missed at the default speed (CT 15, docs/reproduction.md); a slower
    // defense converges later, so the search can reach it. The outer ring is met and not searched.
    let fit = claims_fit(tmp.path(), "\n[reach]\nevaluations = 8\nclaims = [\"fig2.*\"]\n");
    let overlay = write(tmp.path(), "cal.toml", "[defense]\nv_max = 10.0\n");
    let out = tmp.path().join("reach");
    let o = bin().arg("fit").arg(&fit).arg("--reach").arg(&overlay).arg("--out").arg(&out).arg("-q").output().unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    let rows = skinswarm::reach::read(&out.join("reach.csv")).unwrap();
    let ct = rows.iter().find(|r| r.claim == "fig2.ct").expect("fig2.ct is missed at v_max 10 and searched");
    assert!(ct.start < 31.0, "{ct:?}");
    assert!(ct.best >= ct.start && ct.evaluations <= 8, "{ct:?}");
    // The search stops at the first point that meets its claim.
    if ct.met {
        assert!(ct.best >= 31.0);
    }
    assert!(rows.iter().all(|r| r.claim.starts_with("fig2.") && r.claim != "fig2.radius.outer"), "{rows:?}");
    assert_eq!(rows[0].params[0].0, "defense.v_max");
    let m: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("reach.json")).unwrap()).unwrap();
    assert_eq!(m["searched"].as_u64(), Some(rows.len() as u64));

    // reproduce: the roles from the fit file, the best reachable column, the verdicts.
    let rep = tmp.path().join("rep");
    let o = bin()
        .args(["reproduce", "--seeds", "1", "--scenarios"])
        .arg(scenarios())
        .arg("--out")
        .arg(&rep)
        .arg("--overlay")
        .arg(&overlay)
        .arg("--fit")
        .arg(&fit)
        .arg("--reach")
        .arg(out.join("reach.csv"))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    let md = std::fs::read_to_string(rep.join("REPRODUCTION.md")).unwrap();
    let row =
        |id: &str| md.lines().find(|l| l.contains(&format!("| `{id}` |"))).unwrap_or_else(|| panic!("{id}: {md}"));
    assert!(
        row("fig2.ct").contains("| target |") && row("fig2.ct").contains(&format!("{:.1}: ", ct.best)),
        "{}",
        row("fig2.ct")
    );
    assert!(row("fig2.radius.outer").contains("| constraint |"), "{}", row("fig2.radius.outer"));
    assert!(row("sim3.dsr").contains("| held out |"), "{}", row("sim3.dsr"));
    // A claim the calibrated set misses and the search did not cover says so.
    assert!(row("fig3a.lqi.dp2").ends_with("| not searched |"), "{}", row("fig3a.lqi.dp2"));
    assert!(
        md.contains("### Which claims one set meets")
            && md.lines().nth(2).is_some_and(|l| l.starts_with("Claims met: defaults ")),
        "{md}"
    );
}

/// A fit whose start is stable and whose upper bound blows up (tests/guard.rs's repro:
/// dt = 0.5, no damping, no speed limit; dt^2 F_scale / m = 0.25 F_scale, stable below 4).
const BLOW_UP_FIT: &str = r#"
budget = { evaluations = 6 }
initial_step = 0.9

[[parameter]]
keys = ["skin.f_scale"]
min = 1.0
max = 1000.0
scale = "log"
start = 1.0

[[experiment]]
name = "e"
scenario = "BARRIER"
seeds = [1]
overrides = ["steps=40", "output.snapshots=[]", "dt=0.5", "defense.v_max=0", "skin.xi_base=0", "skin.k_damp=0"]

[[target]]
name = "ct"
of = { experiment = "e", statistic = "ct" }
band = [24.0, 30.0]
"#;

#[test]
fn a_fit_that_fails_on_a_blow_up_leaves_fit_json_with_the_error_and_the_evaluations() {
    let tmp = tempfile::tempdir().unwrap();
    let barrier = scenarios().join("barrier.toml");
    let fit = write(tmp.path(), "boom.toml", &BLOW_UP_FIT.replace("BARRIER", barrier.to_str().unwrap()));
    let out = tmp.path().join("out");
    let o = bin().arg("fit").arg(&fit).args(["--backend", "cpu", "-q", "--out"]).arg(&out).output().unwrap();
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("non-finite"), "{}", stderr(&o));
    // As a failed run leaves run.json: the manifest says failed, with the error and the
    // evaluations made before it (the start, F_scale = 1, is stable: at least that one).
    let m: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("fit.json")).unwrap()).unwrap();
    assert_eq!(m["status"], "failed");
    assert!(m["error"].as_str().unwrap().contains("non-finite"), "{}", m["error"]);
    assert_eq!(m["stop"], serde_json::Value::Null);
    let n = m["evaluations"].as_u64().unwrap();
    assert!((1..6).contains(&n), "{n} evaluations");
    assert_eq!(m["best"]["evaluation"], 0, "the stable start is the best so far");
    let csv = std::fs::read_to_string(out.join("fit.csv")).unwrap();
    assert_eq!(csv.lines().count() as u64, 1 + n, "fit.csv holds the same evaluations:\n{csv}");
    // A fit that completes says so.
    let ok = tmp.path().join("ok");
    let layering = scenarios().join("layering.toml");
    let tiny = write(tmp.path(), "tiny.toml", &TINY_FIT.replace("LAYERING", layering.to_str().unwrap()));
    let o = bin().arg("fit").arg(&tiny).args(["--evaluations", "2", "-q", "--out"]).arg(&ok).output().unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    let m: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(ok.join("fit.json")).unwrap()).unwrap();
    assert_eq!(
        (m["status"].as_str(), m["error"].as_str(), m["stop"].as_str()),
        (Some("completed"), None, Some("evaluations"))
    );
}
