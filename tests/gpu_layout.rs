//! The structs that cross to WGSL have the same size and field offsets in Rust
//! and in WGSL, as naga reflects them: those declared with `gpu_struct!`
//! against their generated field lists, the others (`src/gpu/types.rs`,
//! `GridEntry`) against the lists below; and every shader composes and
//! validates with naga.

use std::mem::{offset_of, size_of};

use skinswarm::cpu::build_grid::GridEntry;
use skinswarm::gpu::context::{compose, Members};
use skinswarm::gpu::metrics::GpuMetricView;
use skinswarm::gpu::render::{GpuCircle, GpuView};
use skinswarm::gpu::sort::GpuSortPass;
use skinswarm::gpu::types::{GpuBlock, GpuCounters, GpuSelect, GpuStep};
use skinswarm::kernel::params::{GpuLaw, GpuParams, GpuThreat};

fn module() -> naga::Module {
    naga::front::wgsl::parse_str(&compose("", true, Members::One)).expect("common.wgsl parses")
}

fn render_module() -> naga::Module {
    let src = compose(include_str!("../shaders/render.wgsl"), true, Members::One);
    naga::front::wgsl::parse_str(&src).expect("render.wgsl parses")
}

/// (size, [(member name, offset)]) of the WGSL struct `name`.
fn wgsl_layout(m: &naga::Module, name: &str) -> (u32, Vec<(String, u32)>) {
    let ty =
        m.types.iter().find(|(_, t)| t.name.as_deref() == Some(name)).unwrap_or_else(|| panic!("no struct {name}"));
    match &ty.1.inner {
        naga::TypeInner::Struct { members, span } => {
            (*span, members.iter().map(|mm| (mm.name.clone().unwrap_or_default(), mm.offset)).collect())
        }
        other => panic!("{name} is not a struct: {other:?}"),
    }
}

/// Asserts the WGSL struct has `size` and the listed (member, offset) pairs.
fn check(m: &naga::Module, name: &str, size: usize, fields: &[(&str, usize)]) {
    let (span, members) = wgsl_layout(m, name);
    assert_eq!(span as usize, size, "{name}: WGSL size {span} vs Rust {size}");
    for &(f, off) in fields {
        let w = members.iter().find(|(n, _)| n == f).unwrap_or_else(|| panic!("{name}.{f} missing in WGSL"));
        assert_eq!(w.1 as usize, off, "{name}.{f}: WGSL offset {} vs Rust {off}", w.1);
    }
    // Every WGSL member is checked (no field added on one side only).
    let named: Vec<&str> = fields.iter().map(|f| f.0).collect();
    for (n, _) in &members {
        assert!(named.contains(&n.as_str()) || n.starts_with("_pad"), "{name}.{n} is not checked against Rust");
    }
}

macro_rules! fields {
    ($t:ty; $($rust:ident => $wgsl:literal),* $(,)?) => {
        &[$(($wgsl, offset_of!($t, $rust))),*]
    };
}

/// The structs declared with `gpu_struct!` (src/kernel/params.rs): naga lays
/// out their generated WGSL by WGSL's rules, Rust by `repr(C)`; the sizes and
/// every field's offset agree, and the WGSL has no member the declaration lacks.
#[test]
fn declared_structs_match() {
    let m = module();
    let declared = [
        (GpuParams::WGSL_NAME, size_of::<GpuParams>(), GpuParams::wgsl_fields()),
        (GpuLaw::WGSL_NAME, size_of::<GpuLaw>(), GpuLaw::wgsl_fields()),
        (GpuThreat::WGSL_NAME, size_of::<GpuThreat>(), GpuThreat::wgsl_fields()),
    ];
    for (name, size, fields) in &declared {
        assert!(fields.len() >= 7, "{name}: only {} fields", fields.len());
        check(&m, name, *size, fields);
        // The members come in declaration order too (naga keeps the source order).
        let (_, members) = wgsl_layout(&m, name);
        let order: Vec<&str> = members.iter().map(|(n, _)| n.as_str()).filter(|n| !n.starts_with("_pad")).collect();
        let want: Vec<&str> = fields.iter().map(|f| f.0).collect();
        assert_eq!(order, want, "{name}: WGSL member order");
    }
    // The sizes the kernels were written for: a vec4 row per per-class field,
    // 16-byte strides of the arrays (the uniform address space's rule).
    assert_eq!(size_of::<GpuLaw>(), 32);
    assert_eq!(size_of::<GpuThreat>(), 64, "56 bytes of fields, rounded up to 16");
    assert_eq!(size_of::<GpuParams>() % 16, 0);
}

/// The declared structs reach the shaders only through the generated header:
/// no shader declares them by hand.
#[test]
fn declared_structs_are_not_written_by_hand() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("shaders");
    for e in std::fs::read_dir(&dir).unwrap() {
        let p = e.unwrap().path();
        let src = std::fs::read_to_string(&p).unwrap();
        for name in [GpuParams::WGSL_NAME, GpuLaw::WGSL_NAME, GpuThreat::WGSL_NAME] {
            assert!(!src.contains(&format!("struct {name} {{")), "{} declares struct {name} by hand", p.display());
        }
    }
    let full = compose("", true, Members::Many);
    assert_eq!(full.matches(&GpuParams::wgsl_struct()).count(), 1, "the header holds the generated Params once");
}

#[test]
fn small_structs_match() {
    let m = module();
    check(
        &m,
        "Step",
        size_of::<GpuStep>(),
        fields!(GpuStep;
        q_d => "q_d", p_d => "p_d", p_c => "p_c", d_threat => "d_threat",
        sigma_repel => "sigma_repel", sigma_strength => "sigma_strength", n_barrier => "n_barrier",
        reaction => "reaction", threat_leader => "threat_leader", front => "front", front_n => "front_n",
        n_fronts => "n_fronts"),
    );
    check(
        &m,
        "Select",
        size_of::<GpuSelect>(),
        fields!(GpuSelect;
        prefix_hi => "prefix_hi", prefix_lo => "prefix_lo", shift => "shift", need => "need", done => "done",
        need_any => "need_any", error => "error"),
    );
    check(
        &m,
        "GridEntry",
        size_of::<GridEntry>(),
        fields!(GridEntry; id => "id", group => "group", cell => "cell", pos => "pos"),
    );
    check(
        &m,
        "Block",
        size_of::<GpuBlock>(),
        fields!(GpuBlock; member => "member", first => "first", count => "count", out => "out"),
    );
    check(
        &m,
        "Counters",
        size_of::<GpuCounters>(),
        fields!(GpuCounters;
        n_perceived => "n_perceived", n_alerted => "n_alerted", n_alerted_outer => "n_alerted_outer",
        group_perceived => "group_perceived", cluster_count => "cluster_count", n_clusters => "n_clusters"),
    );
}

#[test]
fn metric_view_matches() {
    let src = compose(include_str!("../shaders/metrics.wgsl"), false, Members::Many);
    let m = naga::front::wgsl::parse_str(&src).expect("metrics.wgsl parses");
    check(
        &m,
        "MetricView",
        size_of::<GpuMetricView>(),
        fields!(GpuMetricView;
        centre => "centre", has_centre => "has_centre", half_angle => "half_angle", class_start => "class_start",
        class_count => "class_count", w_skin => "w_skin", core_radius => "core_radius",
        tree_stride => "tree_stride", def_start => "def_start", n_def_all => "n_def_all"),
    );
}

#[test]
fn sort_pass_matches() {
    let src = compose(&skinswarm::gpu::sort::sort_wgsl(), false, Members::One);
    let m = naga::front::wgsl::parse_str(&src).expect("sort.wgsl parses");
    check(
        &m,
        "SortPass",
        size_of::<GpuSortPass>(),
        fields!(GpuSortPass; n => "n", shift => "shift", word => "word", tiles => "tiles"),
    );
}

#[test]
fn render_structs_match() {
    let m = render_module();
    check(
        &m,
        "View",
        size_of::<GpuView>(),
        fields!(GpuView;
        center => "center", scale => "scale", size_px => "size_px", viewport => "viewport",
        max_links => "max_links", threat_size => "threat_size", outline_scale => "outline_scale",
        defense => "defense", alerted => "alerted", threat => "threat", barrier => "barrier", link => "link"),
    );
    check(
        &m,
        "Circle",
        size_of::<GpuCircle>(),
        fields!(GpuCircle;
        center => "center", radius => "radius", thickness => "thickness", color => "color"),
    );
}

#[test]
fn every_shader_validates_with_naga() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("shaders");
    let mut count = 0;
    for e in std::fs::read_dir(&dir).unwrap() {
        let p = e.unwrap().path();
        let name = p.file_name().unwrap().to_string_lossy().into_owned();
        if ["common.wgsl", "grid.wgsl", "members_one.wgsl", "members_many.wgsl"].contains(&name.as_str())
            || !name.ends_with(".wgsl")
        {
            continue;
        }
        let mut src = std::fs::read_to_string(&p).unwrap();
        if name == "sort.wgsl" {
            src = skinswarm::gpu::sort::sort_wgsl(); // with the constants Rust prepends
        }
        // Passes that declare their own grid bindings (build_grid) do not take
        // grid.wgsl; the others call one of its functions.
        let with_grid = ["next_neighbour(", "cell_range(", "bucket_span("].iter().any(|f| src.contains(f));
        // Every pass in both preludes: a single simulation (uniforms) and an ensemble.
        for members in [Members::One, Members::Many] {
            if name == "render.wgsl" && members == Members::Many {
                continue; // frames are drawn of single simulations
            }
            let full = compose(&src, with_grid, members);
            let module = naga::front::wgsl::parse_str(&full)
                .unwrap_or_else(|e| panic!("{name} ({members:?}): {}", e.emit_to_string(&full)));
            naga::valid::Validator::new(naga::valid::ValidationFlags::all(), naga::valid::Capabilities::all())
                .validate(&module)
                .unwrap_or_else(|e| panic!("{name} ({members:?}): {e:?}"));
        }
        count += 1;
    }
    assert!(count >= 11, "expected a shader per pass, found {count}");
}

#[test]
fn every_cpu_pass_has_a_wgsl_twin_of_the_same_name() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    for e in std::fs::read_dir(root.join("src/cpu")).unwrap() {
        let p = e.unwrap().path();
        let stem = p.file_stem().unwrap().to_string_lossy().into_owned();
        // mod.rs is the CPU runner, passes.rs the twins' entries it calls,
        // view.rs the kernels' inputs (a shader's read bindings), twins.rs the
        // registry of the twins that build.rs generates, dimension.rs the
        // model's definitions per dimension (the passes call them).
        if ["mod", "passes", "view", "twins", "dimension"].contains(&stem.as_str()) {
            continue;
        }
        assert!(
            root.join("shaders").join(format!("{stem}.wgsl")).exists(),
            "src/cpu/{stem}.rs has no shaders/{stem}.wgsl"
        );
    }
}
