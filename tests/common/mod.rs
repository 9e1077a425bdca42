//! Helpers shared by the test files: the binary, the shipped scenarios, a
//! command's stderr, a run's files, a GPU context.

#![allow(dead_code, reason = "each test binary uses some of the shared helpers")]

use skinswarm::gpu::GpuContext;

/// A GPU context, or `None` (with a loud message) when no adapter exists
/// outside CI. In CI a missing adapter is a failure (CI installs lavapipe).
pub fn context() -> Option<GpuContext> {
    match GpuContext::new() {
        Ok(c) => Some(c),
        Err(e) => {
            if std::env::var_os("CI").is_some() {
                panic!("CI is set but no GPU adapter is usable: {e}");
            }
            eprintln!("\n*** SKIPPED: no GPU adapter ({e}) ***\n");
            None
        }
    }
}

/// The `skinswarm` binary built for the tests.
pub fn bin() -> std::process::Command {
    std::process::Command::new(env!("CARGO_BIN_EXE_skinswarm"))
}

/// A shipped scenario file, `scenarios/NAME`.
pub fn scenario_path(name: &str) -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios").join(name)
}

/// A finished command's stderr as text.
pub fn stderr(o: &std::process::Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// The files of a run directory that must agree byte for byte between two runs
/// of the same trajectory: `metrics.csv`, then the snapshots by name.
pub fn run_files(dir: &std::path::Path) -> Vec<(String, Vec<u8>)> {
    let mut out = vec![("metrics.csv".to_string(), std::fs::read(dir.join("metrics.csv")).unwrap())];
    let mut snaps: Vec<_> = std::fs::read_dir(dir.join("snapshots")).unwrap().map(|e| e.unwrap().path()).collect();
    snaps.sort();
    for p in snaps {
        out.push((p.file_name().unwrap().to_string_lossy().into_owned(), std::fs::read(&p).unwrap()));
    }
    out
}

/// Every step's metrics of every member of `engine`.
pub fn series_of(
    members: &[skinswarm::Scenario],
    engine: &mut skinswarm::run::Engine,
) -> Vec<Vec<skinswarm::metrics::StepMetrics>> {
    let mut series = vec![Vec::new(); members.len()];
    skinswarm::run::simulate_members(members, engine, |m, _| {
        for (s, x) in series.iter_mut().zip(m) {
            s.push(*x);
        }
        true
    })
    .unwrap_or_else(|e| panic!("{e}"));
    series
}

/// Every step's metrics of `members` stepped as one ensemble (first), and of
/// each member run alone as an ensemble of one (second), on the CPU.
pub fn cpu_together_and_alone(members: &[skinswarm::Scenario]) -> (Vec<Series>, Vec<Series>) {
    use skinswarm::cpu::CpuSim;
    use skinswarm::run::Engine;
    let together = series_of(members, &mut Engine::Cpu(Box::new(CpuSim::ensemble(members))));
    let alone = members
        .iter()
        .map(|sc| {
            let one = std::slice::from_ref(sc);
            series_of(one, &mut Engine::Cpu(Box::new(CpuSim::ensemble(one)))).remove(0)
        })
        .collect();
    (together, alone)
}

/// [`cpu_together_and_alone`] on the GPU (each run alone on a fresh context).
pub fn gpu_together_and_alone(members: &[skinswarm::Scenario], ctx: GpuContext) -> (Vec<Series>, Vec<Series>) {
    use skinswarm::gpu::GpuSim;
    use skinswarm::run::Engine;
    let gpu = |ms: &[skinswarm::Scenario], ctx: GpuContext| {
        let sim = GpuSim::ensemble(ms, ctx).unwrap_or_else(|e| panic!("{e}"));
        series_of(ms, &mut Engine::Gpu(Box::new(sim)))
    };
    let together = gpu(members, ctx);
    let alone = members
        .iter()
        .map(|sc| gpu(std::slice::from_ref(sc), GpuContext::new().unwrap_or_else(|e| panic!("{e}"))).remove(0))
        .collect();
    (together, alone)
}

/// One run's metrics, step by step.
pub type Series = Vec<skinswarm::metrics::StepMetrics>;
