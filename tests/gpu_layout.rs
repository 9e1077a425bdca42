//! The structs that cross to WGSL have the same size and field offsets in Rust
//! and in WGSL, as naga reflects them: those declared with `gpu_struct!`
//! (src/kernel/params.rs, src/gpu/types.rs) against their generated field
//! lists, `GridEntry` against the list below; the parameters declared
//! `=> kernel` reach their `GpuParams` field; and every shader composes and
//! validates with naga.

use std::mem::{offset_of, size_of};

use skinswarm::cpu::build_grid::GridEntry;
use skinswarm::gpu::context::{compose, Members};
use skinswarm::gpu::types::{
    GpuBlock, GpuCircle, GpuCounters, GpuMetricCounters, GpuMetricView, GpuSelect, GpuSortPass, GpuStep, GpuStep3,
    GpuView,
};
use skinswarm::kernel::params::{GpuLaw, GpuParams, GpuThreat, MemberLayout};
use skinswarm::params::decl::KernelValue;
use skinswarm::params::{Detection, Fusion};

/// What `gpu_struct!` generates for one struct.
struct Declared {
    /// The WGSL name.
    name: &'static str,
    /// The Rust size.
    size: usize,
    /// Each field's name and Rust offset.
    fields: Vec<(&'static str, usize)>,
    /// The WGSL declaration.
    wgsl: String,
}

/// Every struct declared with `gpu_struct!`.
fn declared() -> Vec<Declared> {
    macro_rules! of {
        ($($t:ty),*) => {
            vec![$(Declared {
                name: <$t>::WGSL_NAME,
                size: size_of::<$t>(),
                fields: <$t>::wgsl_fields(),
                wgsl: <$t>::wgsl_struct(),
            }),*]
        };
    }
    of!(
        GpuParams,
        GpuLaw,
        GpuThreat,
        GpuStep,
        GpuSelect,
        GpuBlock,
        GpuCounters,
        GpuMetricCounters,
        GpuMetricView,
        GpuView,
        GpuCircle,
        GpuSortPass,
        skinswarm::obstacle::GpuObstacle
    )
}

fn module() -> naga::Module {
    naga::front::wgsl::parse_str(&compose("", true, Members::One)).expect("common.wgsl parses")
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

/// The structs declared with `gpu_struct!`: naga lays out their generated
/// WGSL (in the header of every shader) by WGSL's rules, Rust by `repr(C)`;
/// the sizes and every field's offset agree, the members come in declaration
/// order, and the WGSL has no member the declaration lacks.
#[test]
fn declared_structs_match() {
    let m = module();
    let all = declared();
    assert_eq!(all.len(), 13);
    for Declared { name, size, fields, .. } in &all {
        assert!(!fields.is_empty(), "{name}: no fields");
        check(&m, name, *size, fields);
        // The members come in declaration order too (naga keeps the source order).
        let (_, members) = wgsl_layout(&m, name);
        let order: Vec<&str> = members.iter().map(|(n, _)| n.as_str()).filter(|n| !n.starts_with("_pad")).collect();
        let want: Vec<&str> = fields.iter().map(|f| f.0).collect();
        assert_eq!(order, want, "{name}: WGSL member order");
    }
    // The sizes the kernels were written for: a vec4 row per per-class field,
    // 16-byte strides of the arrays (the uniform address space's rule), vec2 at 8.
    assert_eq!(size_of::<GpuLaw>(), 32);
    assert_eq!(size_of::<GpuThreat>(), 64, "56 bytes of fields, rounded up to 16");
    assert_eq!(size_of::<skinswarm::obstacle::GpuObstacle>(), 48, "the obstacle format of issue 22");
    assert_eq!(size_of::<GpuParams>() % 16, 0);
    assert_eq!(size_of::<GpuStep>(), 208, "4 vec2, 4 scalars, 8 vec4 rows, a vec4<u32>, n_fronts padded to 16");
    assert_eq!(offset_of!(GpuStep, threat_leader), 48);
    assert_eq!(
        size_of::<GpuView>(),
        16 * 15 + 80,
        "15 colours, then 19 scalar words (10 of the view, 9 of the 3-D depth cue) padded to 80 bytes"
    );
    assert_eq!(offset_of!(GpuCircle, color), 16);
    // The atomic counters: arrays of atomic<u32> have stride 4 (storage rules).
    assert_eq!(offset_of!(GpuCounters, group_perceived), 12);
    assert_eq!(size_of::<GpuCounters>(), 48);
    assert_eq!(size_of::<GpuMetricCounters>(), 48, "10 words padded to 48 bytes");
}

/// The 3-D `Step` ([`GpuStep3`]): naga lays out the header composed in 3-D
/// as Rust does (every field at its offset, scalars in the fourth word of the
/// vectors' rows, the lanes' arrays of vec3 at a stride of 16).
#[test]
fn the_3d_step_matches() {
    let full = skinswarm::gpu::shader::compose_in(skinswarm::gpu::shader::Dim::Three, "", true, Members::One);
    let m = naga::front::wgsl::parse_str(&full).expect("the 3-D header parses");
    check(&m, GpuStep3::WGSL_NAME, size_of::<GpuStep3>(), &GpuStep3::wgsl_fields());
    assert_eq!(offset_of!(GpuStep3, sigma_repel), 12, "a scalar after a vec3 in its row");
    assert_eq!(offset_of!(GpuStep3, threat_q), 64);
    assert_eq!(size_of::<GpuStep3>(), 64 + 3 * 64 + 3 * 16 + 16, "4 rows, 3 arrays of 4 vec3, 3 vec4, n_fronts");
    // The metric view is the same struct in both dimensions.
    check(&m, GpuMetricView::WGSL_NAME, size_of::<GpuMetricView>(), &GpuMetricView::wgsl_fields());
}

/// The declared structs reach the shaders only through the generated header:
/// no shader declares them by hand, and the header holds each once.
#[test]
fn declared_structs_are_not_written_by_hand() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("shaders");
    for e in std::fs::read_dir(&dir).unwrap() {
        let p = e.unwrap().path();
        let src = std::fs::read_to_string(&p).unwrap();
        for Declared { name, .. } in declared() {
            assert!(!src.contains(&format!("struct {name} {{")), "{} declares struct {name} by hand", p.display());
        }
    }
    let full = compose("", true, Members::Many);
    for Declared { name, wgsl, .. } in declared() {
        assert_eq!(full.matches(&wgsl).count(), 1, "the header holds the generated {name} once");
    }
}

/// Each parameter declared `=> kernel` (src/params.rs) reaches its field of
/// `GpuParams`: every one set to a value of its own in a scenario, the field
/// at its offset holds exactly that value (f32 bits, u32, bool as 0 / 1).
#[test]
fn kernel_parameters_reach_their_fields() {
    let kernel = GpuParams::KERNEL_PARAMS;
    assert!(kernel.len() >= 20, "only {} kernel parameters", kernel.len());
    for key in ["defense.v_max", "skin.enabled", "response.k_contact", "response.cluster_gap"] {
        assert!(kernel.iter().any(|(k, _)| *k == key), "{key} is not declared => kernel");
    }
    // A table left out of written scenarios at its defaults is written off them
    // (its keys are overwritten below): `[obstacle]`, `[sensing]` and `[network]` (ideal).
    let mut sc = skinswarm::Scenario::default();
    sc.obstacle.c1 += 1.0;
    sc.sensing.line_of_sight = true;
    sc.network.loss = 0.5;
    let mut table = toml::Table::try_from(sc).unwrap();
    let mut want = Vec::new();
    for (i, (key, field)) in kernel.iter().enumerate() {
        let (t, name) = key.split_once('.').unwrap();
        let v = table[t].as_table_mut().unwrap().get_mut(name).unwrap_or_else(|| panic!("no key {key}"));
        // A value of its own per parameter (exact in f32), so a copy from the wrong field shows.
        let bits = match v {
            toml::Value::Float(_) => {
                let x = 0.5 + i as f32 / 8.0;
                *v = toml::Value::Float(x as f64);
                x.to_bits()
            }
            toml::Value::Integer(_) => {
                *v = toml::Value::Integer(3 + i as i64);
                3 + i as u32
            }
            toml::Value::Boolean(b) => {
                *b = !*b;
                *b as u32
            }
            toml::Value::String(s) => {
                // An enumeration: its other variant, and the code the kernels read for it.
                let (other, code) = match *key {
                    "sensing.detection" => ("falloff", Detection::Falloff.gpu()),
                    "sensing.fusion" => ("own", Fusion::Own.gpu()),
                    _ => panic!("{key}: an enumeration this test does not know; add its variants"),
                };
                assert_ne!(s.as_str(), other, "{key}: the default is the variant the test switches to");
                *s = other.to_string();
                code
            }
            other => panic!("{key}: {other:?} is no f32, u32, bool or enumeration"),
        };
        want.push((*field, bits));
    }
    let sc: skinswarm::Scenario = table.try_into().unwrap();
    let p = GpuParams::new(&sc, &MemberLayout::alone(10, 20, 64, 16));
    let words: &[u32] = bytemuck::cast_slice(std::slice::from_ref(&p));
    let fields = GpuParams::wgsl_fields();
    for (field, bits) in want {
        let off = fields.iter().find(|f| f.0 == field).unwrap_or_else(|| panic!("no field {field}")).1;
        assert_eq!(words[off / 4], bits, "GpuParams.{field}");
    }
}

/// `GridEntry` is written by hand on both sides (its layout is per dimension).
#[test]
fn grid_entry_matches() {
    check(
        &module(),
        "GridEntry",
        size_of::<GridEntry>(),
        fields!(GridEntry; id => "id", group => "group", cell => "cell", pos => "pos"),
    );
}

#[test]
fn every_shader_validates_with_naga() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("shaders");
    let mut count = 0;
    for e in std::fs::read_dir(&dir).unwrap() {
        let p = e.unwrap().path();
        let name = p.file_name().unwrap().to_string_lossy().into_owned();
        // Fragments: the prelude pieces, and the modules a pass asks for by
        // `// compose:` (validated inside the passes that compose them).
        let module = skinswarm::gpu::shader::MODULES.iter().any(|m| format!("{}.wgsl", m.0) == name);
        if ["common.wgsl", "grid.wgsl", "members_one.wgsl", "members_many.wgsl"].contains(&name.as_str())
            || module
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
