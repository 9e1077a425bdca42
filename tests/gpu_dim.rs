//! The WGSL composed per dimension from the same shader files
//! (src/kernel/dim.rs, `compose_in`): every dimension-free module composes and
//! validates with naga in 2-D and in 3-D, the planar ones in 2-D only (and the
//! list of which is which is exact); naga lays `GridEntry` out as the Rust
//! grid expects in both dimensions; every vector storage array has the stride
//! the buffers' size rules give; and, on a GPU adapter, the 3-D header's Morton
//! code, coarse key and cell loop compute what the split of issue 18 states.

use std::mem::offset_of;

use skinswarm::buffers::ElemKind;
use skinswarm::cpu::build_grid::GridEntry;
use skinswarm::gpu::buffers::element_bytes;
use skinswarm::gpu::shader::{compose_in, Dim, Members};

mod common;

/// The modules that are the same text in both dimensions: every module of the
/// step and the metrics (what differs, `Step`'s layout and the model's
/// per-dimension definitions, comes from the header).
const DIMENSION_FREE: &[&str] = &[
    "alpha",
    "barrier",
    "beta",
    "build_grid",
    "contact",
    "detect",
    "integrate",
    "metrics",
    "network",
    "olfati_saber",
    "propagate",
    "reduce_threats",
    "render",
    "select_barrier",
    "skin",
    "sort",
];

/// The modules that compose in 2-D only, and why (none: the renderer draws
/// both dimensions, tests/render_3d.rs).
const PLANAR: &[(&str, &str)] = &[];

/// The source of `shaders/<name>.wgsl` as the GPU composes it (sort with the
/// constants Rust prepends), and whether it takes grid.wgsl.
fn source(name: &str) -> (String, bool) {
    let src = if name == "sort" {
        skinswarm::gpu::sort::sort_wgsl()
    } else {
        skinswarm::gpu::sources::shader_source(name).unwrap_or_else(|| panic!("no shader {name}")).to_string()
    };
    let with_grid = ["next_neighbour(", "cell_range(", "bucket_span(", "may_have("].iter().any(|f| src.contains(f));
    (src, with_grid)
}

/// The module composed in `dim`, parsed and validated by naga.
fn validated(dim: Dim, src: &str, with_grid: bool, members: Members) -> Result<naga::Module, String> {
    let full = compose_in(dim, src, with_grid, members);
    let module = naga::front::wgsl::parse_str(&full).map_err(|e| e.emit_to_string(&full))?;
    naga::valid::Validator::new(naga::valid::ValidationFlags::all(), naga::valid::Capabilities::all())
        .validate(&module)
        .map_err(|e| format!("{e:?}"))?;
    Ok(module)
}

fn preludes(name: &str) -> Vec<Members> {
    if name == "render" {
        vec![Members::One] // frames are drawn of single simulations
    } else {
        vec![Members::One, Members::Many]
    }
}

#[test]
fn dimension_free_modules_compose_in_both_dimensions() {
    // The fragments alone (header, prelude, common, grid).
    for dim in Dim::ALL {
        for members in [Members::One, Members::Many] {
            validated(dim, "", true, members).unwrap_or_else(|e| panic!("common + grid ({dim:?}, {members:?}): {e}"));
        }
    }
    for &name in DIMENSION_FREE {
        let (src, grid) = source(name);
        for dim in Dim::ALL {
            for members in preludes(name) {
                validated(dim, &src, grid, members).unwrap_or_else(|e| panic!("{name} ({dim:?}, {members:?}): {e}"));
            }
        }
    }
}

#[test]
fn planar_modules_compose_in_2d_only_and_the_lists_are_exact() {
    for &(name, why) in PLANAR {
        let (src, grid) = source(name);
        for members in preludes(name) {
            validated(Dim::Two, &src, grid, members).unwrap_or_else(|e| panic!("{name} ({members:?}): {e}"));
        }
        // Once a planar module composes in 3-D it belongs to DIMENSION_FREE.
        assert!(
            validated(Dim::Three, &src, grid, Members::One).is_err(),
            "{name} composes in 3-D now ({why}): move it to DIMENSION_FREE"
        );
    }
    let mut listed: Vec<&str> = DIMENSION_FREE.iter().copied().chain(PLANAR.iter().map(|p| p.0)).collect();
    listed.sort_unstable();
    let mut shaders = skinswarm::gpu::sources::SHADERS.to_vec();
    shaders.push("sort"); // composed by src/gpu/sort.rs (its constants prepended)
    shaders.sort_unstable();
    shaders.dedup();
    assert_eq!(listed, shaders, "every shader module is either dimension-free or listed as planar");
}

/// (size, [(member, offset)]) of struct `name`, and the stride of `entries`.
fn grid_entry_layout(m: &naga::Module) -> (u32, Vec<(String, u32)>, u32) {
    let (_, ty) = m.types.iter().find(|(_, t)| t.name.as_deref() == Some("GridEntry")).expect("GridEntry");
    let naga::TypeInner::Struct { members, span } = &ty.inner else { panic!("GridEntry is not a struct") };
    let fields = members.iter().map(|mm| (mm.name.clone().unwrap_or_default(), mm.offset)).collect();
    let entries = m.global_variables.iter().find(|(_, g)| g.name.as_deref() == Some("entries")).expect("entries").1;
    let naga::TypeInner::Array { stride, .. } = m.types[entries.ty].inner else { panic!("entries is not an array") };
    (*span, fields, stride)
}

#[test]
fn grid_entry_has_the_stated_layout_in_both_dimensions() {
    let offsets = |v: &[(&str, u32)]| v.iter().map(|&(n, o)| (n.to_string(), o)).collect::<Vec<_>>();
    // 2-D: unchanged, and the Rust grid's entry (src/cpu/build_grid.rs).
    let m = validated(Dim::Two, "", true, Members::One).unwrap();
    let (size, fields, stride) = grid_entry_layout(&m);
    assert_eq!((size, stride), (24, 24));
    assert_eq!(fields, offsets(&[("id", 0), ("group", 4), ("cell", 8), ("pos", 16)]));
    assert_eq!(size as usize, std::mem::size_of::<GridEntry>());
    let rust = [
        offset_of!(GridEntry, id),
        offset_of!(GridEntry, group),
        offset_of!(GridEntry, cell),
        offset_of!(GridEntry, pos),
    ];
    assert_eq!(fields.iter().map(|f| f.1 as usize).collect::<Vec<_>>(), rust);
    // 3-D: {cell: vec3<i32>, id, pos: vec3<f32>, group}, 32 B, array stride 32.
    let m = validated(Dim::Three, "", true, Members::One).unwrap();
    let (size, fields, stride) = grid_entry_layout(&m);
    assert_eq!((size, stride), (32, 32));
    assert_eq!(fields, offsets(&[("cell", 0), ("id", 12), ("pos", 16), ("group", 28)]));
    for dim in Dim::ALL {
        let (size, _, _) = grid_entry_layout(&validated(dim, "", true, Members::One).unwrap());
        assert_eq!(size as usize, dim.grid_entry_bytes(), "{dim:?}: the buffers' size rule");
    }
}

#[test]
fn vector_arrays_have_the_strides_of_the_size_rules() {
    // Every storage array of f32 vectors a module declares (the state's pos
    // and vel, force, push, ...) has the element bytes the buffers are sized
    // by: vec2<f32> (8) in 2-D, vec3<f32> (16) in 3-D.
    for dim in Dim::ALL {
        let want = element_bytes(ElemKind::Vector, dim) as u32;
        let mut seen = 0;
        for &name in DIMENSION_FREE {
            let (src, grid) = source(name);
            let m = validated(dim, &src, grid, Members::One).unwrap();
            for (_, g) in m.global_variables.iter() {
                if !matches!(g.space, naga::AddressSpace::Storage { .. }) {
                    continue; // BIN_EDGES, the planar azimuth edges, is private
                }
                let naga::TypeInner::Array { base, stride, .. } = m.types[g.ty].inner else { continue };
                if let naga::TypeInner::Vector { size, scalar } = m.types[base].inner {
                    // Not vectors of the space: vec4 arrays (the metric trees' lanes)
                    // and region_edge (the sphere's sectors' planar edges).
                    let planar = g.name.as_deref() == Some("region_edge");
                    if scalar.kind == naga::ScalarKind::Float && size != naga::VectorSize::Quad && !planar {
                        assert_eq!(size as u32, dim.n(), "{name}.{:?} ({dim:?})", g.name);
                        assert_eq!(stride, want, "{name}.{:?} ({dim:?})", g.name);
                        seen += 1;
                    }
                }
            }
        }
        assert!(seen >= 10, "{dim:?}: only {seen} vector arrays found");
    }
}

/// The Morton code of the split: bit b of x, y, z at 3b, 3b + 1, 3b + 2 (low 10 bits each).
fn morton3(c: [i32; 3]) -> u32 {
    let mut m = 0u32;
    for b in 0..10 {
        for (axis, &v) in c.iter().enumerate() {
            m |= ((v as u32 >> b) & 1) << (3 * b + axis as u32);
        }
    }
    m
}

/// The coarse key of the split (before mix32).
fn coarse_key3(c: [i32; 3], g: u32) -> u32 {
    (c[0] as u32).wrapping_mul(0x8da6_b343)
        ^ (c[1] as u32).wrapping_mul(0xd816_3841)
        ^ (c[2] as u32).wrapping_mul(0xcb1a_b31f)
        ^ g.wrapping_mul(0x9e37_79b9)
}

/// A compute shader over the 3-D header: for cell k, its Morton code and
/// coarse key; then the cells of the box [lo, hi] in next_cell's order.
const PROBE: &str = "
@group(0) @binding(0) var<storage, read> cells: array<vec4<i32>>;
@group(0) @binding(1) var<storage, read_write> out: array<u32>;
@group(0) @binding(2) var<storage, read_write> walk: array<vec4<i32>>;

@compute @workgroup_size(1)
fn probe() {
    let n = arrayLength(&cells) - 2u;
    for (var k = 0u; k < n; k++) {
        let c = cells[k].xyz;
        out[2u * k] = morton(c);
        out[2u * k + 1u] = coarse_key(c, u32(cells[k].w));
    }
    let lo = cells[n].xyz;
    let hi = cells[n + 1u].xyz;
    var c = lo;
    var i = 0u;
    loop {
        walk[i] = vec4<i32>(c, 0);
        i++;
        if (!next_cell(&c, lo, hi) || i >= arrayLength(&walk)) {
            break;
        }
    }
}
";

/// The probe's cells (x, y, z, group), then the box's low and high cells.
fn probe_cells() -> Vec<[i32; 4]> {
    let mut cells: Vec<[i32; 4]> = vec![
        [0, 0, 0, 0],
        [1, 0, 0, 1],
        [0, 1, 0, 0],
        [0, 0, 1, 1],
        [1023, 1023, 1023, 0],
        [1024, 5, 7, 1],
        [-1, -2, -3, 0],
        [-512, 300, -77, 1],
    ];
    // A spread of cells, including negative ones and beyond 10 bits.
    let mut s = 0x2545_f491u32;
    for _ in 0..56 {
        let mut next = || {
            s ^= s << 13;
            s ^= s >> 17;
            s ^= s << 5;
            s as i32 >> 18
        };
        cells.push([next(), next(), next(), (s & 1) as i32]);
    }
    let (lo, hi) = PROBE_BOX;
    cells.push([lo[0], lo[1], lo[2], 0]);
    cells.push([hi[0], hi[1], hi[2], 0]);
    cells
}

/// The probe's box of cells (3 x 2 x 3).
const PROBE_BOX: ([i32; 3], [i32; 3]) = ([-1, 2, -3], [1, 3, -1]);

/// The CPU grid's 3-D cells (`space::Cell` for `IVec3`) compute the split's
/// Morton code, coarse key and box order: the same reference the GPU probe
/// is checked against, so the two grids agree.
#[test]
fn the_cpu_grid_computes_the_stated_codes_and_order() {
    use skinswarm::space::Cell;
    let cells = probe_cells();
    for c in &cells[..cells.len() - 2] {
        let cell = [c[0], c[1], c[2]];
        let ivec = glam::IVec3::from_array(cell);
        let g = c[3] as u32;
        assert_eq!(skinswarm::space::morton3(cell[0] as u32, cell[1] as u32, cell[2] as u32), morton3(cell));
        let mask = (1u32 << 20) - 1;
        assert_eq!(ivec.coarse_bucket(g, mask), skinswarm::rng::mix32(coarse_key3(cell, g)) & mask, "{cell:?}");
        let half = mask >> 1;
        assert_eq!(ivec.bucket(g, mask), (morton3(cell) & half) | ((g & 1) * (half + 1)), "{cell:?}");
    }
    let (lo, hi) = PROBE_BOX;
    let mut order = Vec::new();
    glam::IVec3::any_in(glam::IVec3::from_array(lo), glam::IVec3::from_array(hi), |c| {
        order.push([c.x, c.y, c.z]);
        false
    });
    let want: Vec<[i32; 3]> = (lo[2]..=hi[2])
        .flat_map(|z| (lo[1]..=hi[1]).flat_map(move |y| (lo[0]..=hi[0]).map(move |x| [x, y, z])))
        .collect();
    assert_eq!(order, want);
}

#[test]
fn the_3d_header_computes_the_stated_codes_and_order_on_a_gpu() {
    use wgpu::util::DeviceExt;
    let Some(ctx) = common::context() else { return };
    let cells = probe_cells();
    let n = cells.len() - 2;
    let (lo, hi) = PROBE_BOX;
    let box_cells = 3 * 2 * 3;

    // The 3-D header alone (no prelude: these functions read no P).
    let src = format!("{}{PROBE}", skinswarm::kernel::dim::dim_header(Dim::Three));
    let module = naga::front::wgsl::parse_str(&src).unwrap_or_else(|e| panic!("{}", e.emit_to_string(&src)));
    naga::valid::Validator::new(naga::valid::ValidationFlags::all(), naga::valid::Capabilities::all())
        .validate(&module)
        .expect("the probe validates");
    let dev = &ctx.device;
    let shader = dev.create_shader_module(wgpu::ShaderModuleDescriptor {
        label: Some("dim probe"),
        source: wgpu::ShaderSource::Wgsl(src.into()),
    });
    let storage = wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC;
    let input = dev.create_buffer_init(&wgpu::util::BufferInitDescriptor {
        label: Some("cells"),
        contents: bytemuck::cast_slice(&cells),
        usage: wgpu::BufferUsages::STORAGE,
    });
    let out_bytes = (8 * n) as u64;
    let walk_bytes = (16 * (box_cells + 1)) as u64;
    let out = dev.create_buffer(&wgpu::BufferDescriptor {
        label: Some("out"),
        size: out_bytes,
        usage: storage,
        mapped_at_creation: false,
    });
    let walk = dev.create_buffer(&wgpu::BufferDescriptor {
        label: Some("walk"),
        size: walk_bytes,
        usage: storage,
        mapped_at_creation: false,
    });
    let pipeline = dev.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
        label: Some("dim probe"),
        layout: None,
        module: &shader,
        entry_point: Some("probe"),
        compilation_options: Default::default(),
        cache: None,
    });
    let group = dev.create_bind_group(&wgpu::BindGroupDescriptor {
        label: Some("dim probe"),
        layout: &pipeline.get_bind_group_layout(0),
        entries: &[
            wgpu::BindGroupEntry { binding: 0, resource: input.as_entire_binding() },
            wgpu::BindGroupEntry { binding: 1, resource: out.as_entire_binding() },
            wgpu::BindGroupEntry { binding: 2, resource: walk.as_entire_binding() },
        ],
    });
    let mut enc = dev.create_command_encoder(&Default::default());
    {
        let mut pass = enc.begin_compute_pass(&Default::default());
        pass.set_pipeline(&pipeline);
        pass.set_bind_group(0, &group, &[]);
        pass.dispatch_workgroups(1, 1, 1);
    }
    ctx.queue.submit([enc.finish()]);
    let got: Vec<u32> = bytemuck::cast_slice(&ctx.read(&out, 0, out_bytes).expect("read back")).to_vec();
    let order: Vec<[i32; 4]> = bytemuck::cast_slice(&ctx.read(&walk, 0, walk_bytes).expect("read back")).to_vec();

    for (k, c) in cells[..n].iter().enumerate() {
        let cell = [c[0], c[1], c[2]];
        assert_eq!(got[2 * k], morton3(cell), "morton of {cell:?}");
        assert_eq!(got[2 * k + 1], coarse_key3(cell, c[3] as u32), "coarse key of {cell:?}, group {}", c[3]);
    }
    // The box's cells by z, then y, then x (x fastest), each once, then no more.
    let mut want = Vec::new();
    for z in lo[2]..=hi[2] {
        for y in lo[1]..=hi[1] {
            for x in lo[0]..=hi[0] {
                want.push([x, y, z, 0]);
            }
        }
    }
    assert_eq!(&order[..box_cells], &want[..]);
    assert_eq!(order[box_cells], [0; 4], "next_cell ends after the last cell");
}
