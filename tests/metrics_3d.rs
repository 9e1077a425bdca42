//! The metrics in three dimensions (`glam::Vec3A`) against hand-worked
//! numbers (docs/model.md, "The metrics in three dimensions"): Psi_angular on
//! the sphere (a uniform random scatter near e^-1, an even spread at 1, a
//! clump at 0), the DRUR cone, the TDT turn between velocity vectors, the
//! thread-count independence of the 3-D sums; and the 2-D path's sums, bit
//! for bit main's (56c7fc4) for two shipped scenarios' states, with the
//! radial sums of the same states lifted to z = 0 equal to them.

use std::path::Path;

use glam::{Vec2, Vec3A};
use skinswarm::analysis::ThreatAnalysis;
use skinswarm::codec::{Reader, Writer};
use skinswarm::cpu::reduce_threats::sphere::Sphere;
use skinswarm::cpu::CpuSim;
use skinswarm::metrics::{angular_regions, metric_sums, symmetry, MetricSpace, MetricSums, MetricsTracker};
use skinswarm::params::THREAT_CLASS;
use skinswarm::state::Agents;
use skinswarm::Scenario;

fn scenario(name: &str) -> Scenario {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios").join(format!("{name}.toml"));
    Scenario::load(&path, &[]).unwrap_or_else(|e| panic!("{e}"))
}

/// splitmix64: a fixed stream of uniform numbers in [0, 1).
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        (z ^ (z >> 31)) as f64 / 2f64.powi(64)
    }

    /// A direction uniform on the sphere (Archimedes: z uniform in [-1, 1]).
    fn direction(&mut self) -> Vec3A {
        let z = 2.0 * self.next() - 1.0;
        let phi = std::f64::consts::TAU * self.next();
        let r = (1.0 - z * z).sqrt();
        Vec3A::new((r * phi.cos()) as f32, (r * phi.sin()) as f32, z as f32)
    }
}

/// A 3-D state about `q`: defense agent `i` of class `class[i]` at
/// `q + r_target[class] dir[i]` (alerted where `alert[i]`), then threats at
/// `threats`; the scenario's class counts and threat count set to match.
fn state(sc: &mut Scenario, q: Vec3A, def: &[(u32, Vec3A, bool)], threats: &[(Vec3A, Vec3A)]) -> Agents<Vec3A> {
    let n_def = def.len();
    let mut a = Agents::<Vec3A>::filled(n_def + threats.len(), n_def);
    sc.defense.counts = [0; 3];
    for (i, &(k, dir, alert)) in def.iter().enumerate() {
        a.class[i] = k;
        a.pos[i] = q + dir * sc.skin.r_target[k as usize];
        a.alert[i] = alert as u32;
        sc.defense.counts[k as usize] += 1;
    }
    for (j, &(p, v)) in threats.iter().enumerate() {
        a.class[n_def + j] = THREAT_CLASS;
        a.pos[n_def + j] = p;
        a.vel[n_def + j] = v;
    }
    sc.threat.count = threats.len() as u32;
    sc.threats.clear();
    a
}

fn sums3(a: &mut Agents<Vec3A>, q: Vec3A, sc: &Scenario) -> MetricSums {
    metric_sums(&a.as_slices(), q, sc, &mut Vec::new())
}

/// `n` directions of a Fibonacci (golden-angle) lattice on the sphere.
fn fibonacci(n: usize) -> Vec<Vec3A> {
    let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
    (0..n)
        .map(|i| {
            let z = 1.0 - (2 * i + 1) as f64 / n as f64;
            let r = (1.0 - z * z).sqrt();
            let phi = golden * i as f64;
            Vec3A::new((r * phi.cos()) as f32, (r * phi.sin()) as f32, z as f32)
        })
        .collect()
}

#[test]
fn psi_angular_on_the_sphere_scores_scatter_spread_and_clump() {
    let mut sc = scenario("layering");
    let q = Vec3A::new(5.0, -3.0, 2.0);

    // (1) A uniform random scatter of 4000 agents (three interleaved classes
    // of 1334, 1333, 1333; M_k = 334, 333, 333 regions). The counts are
    // multinomial: E[sum_b (c_b - n/M)^2] = n (1 - 1/M), so each class's
    // exponent has mean 1 - 1/M (0.997) and, with Poisson counts of mean
    // lambda = 4 (Var((c - lambda)^2) = lambda + 2 lambda^2 = 36 per region),
    // standard deviation sqrt(36 M) / n = 0.082; Psi_k = 0.369 +- 0.030, and
    // the class-weighted mean of three +- 0.0175. The tolerance is 3 sigma.
    let mut rng = Rng(0x5eed_0021);
    let def: Vec<(u32, Vec3A, bool)> = (0..4000).map(|i| ((i % 3) as u32, rng.direction(), false)).collect();
    let mut a = state(&mut sc, q, &def, &[]);
    let s = sums3(&mut a, q, &sc);
    let psi = symmetry::<Vec3A>(&s, &sc).angular as f64;
    let expected = (-(1.0 - 1.0 / 333.3f64)).exp();
    assert!((psi - expected).abs() < 3.0 * 0.0175, "random scatter: Psi_angular {psi}, expected {expected}");
    assert_eq!(s.drur_count, 0, "no threats, no DRUR");

    // (2) Even: four agents at every region's centre of each class's
    // partition: every count is n/M = 4, the sum is 0 and Psi is 1 exactly.
    let mut def = Vec::new();
    for (k, n) in [(0u32, 1332usize), (1, 1332), (2, 1336)] {
        let m = angular_regions(n);
        assert_eq!(4 * m, n);
        let sphere = Sphere::new(m);
        for b in 0..m {
            let c = sphere.centre(b);
            let dir = Vec3A::new(c[0] as f32, c[1] as f32, c[2] as f32);
            def.extend(std::iter::repeat_n((k, dir, false), 4));
        }
    }
    let mut a = state(&mut sc, q, &def, &[]);
    let s = sums3(&mut a, q, &sc);
    assert_eq!(s.gap_dev2, [0.0; 3]);
    assert_eq!(symmetry::<Vec3A>(&s, &sc).angular, 1.0);

    // (3) Even without the partition's help: a Fibonacci lattice (each point
    // alone in an area 4 pi / n, spacing about half a region's width), whose
    // counts stray from 4 only where the lattice and the region boundaries
    // cross. The lattice has no seed: measured 0.909 (n = 4000), far above
    // the scatter's 0.37; the bound 0.85 only guards the definition.
    let def: Vec<(u32, Vec3A, bool)> = fibonacci(4000).into_iter().map(|d| (0, d, false)).collect();
    let mut a = state(&mut sc, q, &def, &[]);
    let s = sums3(&mut a, q, &sc);
    let psi = symmetry::<Vec3A>(&s, &sc).angular;
    assert!(psi > 0.85, "Fibonacci lattice: Psi_angular {psi}");

    // (4) A clump: all n agents of a class in one direction. One region holds
    // n, the other M - 1 none: sum = (n - n/M)^2 + (M - 1)(n/M)^2 =
    // n^2 (1 - 1/M), and Psi = exp(-n (1 - 1/M)), 0 in f32 for n = 1332.
    let dir = Vec3A::new(0.3, -0.4, 0.5).normalize();
    let def: Vec<(u32, Vec3A, bool)> = (0..1332).map(|_| (1, dir, false)).collect();
    let mut a = state(&mut sc, q, &def, &[]);
    let s = sums3(&mut a, q, &sc);
    let (n, m) = (1332.0f64, 333.0f64);
    // The sum of 333 terms of size up to 1.8e6 in f64: relative error ~1e-13.
    assert!((s.gap_dev2[1] / (n * n * (1.0 - 1.0 / m)) - 1.0).abs() < 1e-12, "{}", s.gap_dev2[1]);
    assert_eq!(symmetry::<Vec3A>(&s, &sc).angular, 0.0);

    // (5) Small classes, worked by hand: 8 agents in 2 regions (the
    // hemispheres). All 8 north: counts (8, 0), mean 4, sum 32, Psi =
    // exp(-(32 / 2) / (8 / 2)) = e^-4. Four and four: Psi = 1. Four agents
    // are one region (M = 1): Psi = 1 whatever their directions.
    assert_eq!((angular_regions(8), angular_regions(4), angular_regions(1), angular_regions(6)), (2, 1, 1, 2));
    let north = |z: f32| Vec3A::new(0.6, 0.0, z).normalize();
    let def: Vec<(u32, Vec3A, bool)> = (0..8).map(|i| (0, north(0.2 + 0.1 * i as f32), false)).collect();
    let mut a = state(&mut sc, q, &def, &[]);
    let s = sums3(&mut a, q, &sc);
    assert_eq!(s.gap_dev2[0], 32.0);
    let psi = symmetry::<Vec3A>(&s, &sc).angular;
    assert!((psi as f64 - (-4.0f64).exp()).abs() < 1e-7, "{psi}");
    let def: Vec<(u32, Vec3A, bool)> = (0..8).map(|i| (0, north(if i % 2 == 0 { 0.5 } else { -0.5 }), false)).collect();
    let mut a = state(&mut sc, q, &def, &[]);
    assert_eq!(symmetry::<Vec3A>(&sums3(&mut a, q, &sc), &sc).angular, 1.0);
    let def: Vec<(u32, Vec3A, bool)> = (0..4).map(|_| (2, Vec3A::Z, false)).collect();
    let mut a = state(&mut sc, q, &def, &[]);
    let s = sums3(&mut a, q, &sc);
    assert_eq!((s.gap_dev2[2], symmetry::<Vec3A>(&s, &sc).angular), (0.0, 1.0));
}

#[test]
fn drur_counts_the_alerted_defenders_in_the_cone() {
    // The threat centre straight above q (two threats symmetric about the
    // axis), the default half-angle 45 degrees. Defenders at polar angles
    // from the axis: 0, 30, 44 (in), 46, 90 (on the equator), 180 (out), at
    // several azimuths;
    // one unalerted at 0 degrees (out).
    let mut sc = scenario("barrier");
    assert_eq!(sc.metrics.drur_half_angle_deg, 45.0);
    let q = Vec3A::new(1.0, 2.0, -3.0);
    let at = |theta: f32, phi: f32| {
        let (t, p) = (theta.to_radians(), phi.to_radians());
        Vec3A::new(t.sin() * p.cos(), t.sin() * p.sin(), t.cos())
    };
    let def = [
        (2, at(0.0, 0.0), true),
        (2, at(30.0, 10.0), true),
        (1, at(44.0, 200.0), true),
        (2, at(44.0, 300.0), true),
        (2, at(46.0, 45.0), true),
        (0, Vec3A::X, true),
        (2, at(180.0, 0.0), true),
        (2, at(0.0, 0.0), false),
        (1, at(20.0, 90.0), false),
    ];
    let up = Vec3A::new(0.0, 0.0, 80.0);
    let threats = [(q + up + Vec3A::X, Vec3A::ZERO), (q + up - Vec3A::X, Vec3A::ZERO)];
    let mut a = state(&mut sc, q, &def, &threats);
    let s = sums3(&mut a, q, &sc);
    assert_eq!(s.drur_count, 4);
    // Half-angle 90 degrees: the upper hemisphere, with the 46 degrees and
    // the equator's agent (on it exactly, `e . dir = 0`; cos 90 degrees is
    // -4.4e-8 in f32, so 0 >= -4.4e-8 |e| |dir| holds).
    sc.metrics.drur_half_angle_deg = 90.0;
    assert_eq!(sums3(&mut a, q, &sc).drur_count, 6);
    // 180 degrees: every alerted defender.
    sc.metrics.drur_half_angle_deg = 180.0;
    assert_eq!(sums3(&mut a, q, &sc).drur_count, 7);
    // The threat centre at q: no direction, no count.
    let threats = [(q + up, Vec3A::ZERO), (q - up, Vec3A::ZERO)];
    let mut a = state(&mut sc, q, &def, &threats);
    assert_eq!(sums3(&mut a, q, &sc).drur_count, 0);
}

#[test]
fn tdt_turns_by_the_angle_between_mean_velocities() {
    // The turn between two velocity vectors, by hand: (1, 0, 0) to (1, 1, 0)
    // is 45 degrees, to (0, 0, -2) 90, to (-3, 0, 0) 180; (1, 2, 2) to
    // (2, 1, -2) has dot 0: 90. Rounding: acos in f64 of f32 inputs, then
    // f32: a few ulps of the angle.
    let turn = |a: [f32; 3], b: [f32; 3]| <Vec3A as MetricSpace>::turn(Vec3A::from(a), Vec3A::from(b));
    let close = |x: f32, deg: f32| (x - deg.to_radians()).abs() < 1e-6;
    assert!(close(turn([1.0, 0.0, 0.0], [1.0, 1.0, 0.0]), 45.0));
    assert!(close(turn([1.0, 0.0, 0.0], [0.0, 0.0, -2.0]), 90.0));
    assert!(close(turn([1.0, 0.0, 0.0], [-3.0, 0.0, 0.0]), 180.0));
    assert!(close(turn([1.0, 2.0, 2.0], [2.0, 1.0, -2.0]), 90.0));
    assert_eq!(turn([0.0, 3.0, 4.0], [0.0, 6.0, 8.0]), 0.0);
    // In the plane it is the planar turn (the wrapped azimuth difference) to
    // rounding: the planar one carries atan2's f32 error, ~1e-7 rad.
    for (a, b) in [((1.0, 0.2), (-0.3, 0.9)), ((-1.0, -0.1), (-1.0, 0.1)), ((0.5, 0.5), (0.4, -0.6))] {
        let planar = <Vec2 as MetricSpace>::turn(
            <Vec2 as MetricSpace>::agent_heading(Vec2::new(a.0, a.1)).unwrap(),
            <Vec2 as MetricSpace>::agent_heading(Vec2::new(b.0, b.1)).unwrap(),
        );
        let space = turn([a.0, a.1, 0.0], [b.0, b.1, 0.0]);
        assert!((planar - space).abs() < 1e-6, "{a:?} -> {b:?}: {planar} vs {space}");
    }

    // The tracker: mean velocities (1, 0, 0), then (1, 0, 0.5) (a turn of
    // atan(0.5) = 26.6 degrees, under the default 30), then (0, 0, 1) (63.4
    // degrees from the last: a turn), then (0, 0, 1) again (none).
    let mut sc = scenario("threat_turn");
    assert_eq!(sc.metrics.tdt_threshold_deg, 30.0);
    sc.threats.clear();
    let n = sc.n_threat() as f64;
    let mut tracker = MetricsTracker::<Vec3A>::default();
    let an = ThreatAnalysis::<Vec3A>::default();
    let mut tdt = Vec::new();
    for v in [[1.0, 0.0, 0.0], [1.0, 0.0, 0.5], [0.0, 0.0, 1.0], [0.0, 0.0, 1.0]] {
        let s = MetricSums { threat_sum_vel: v.map(|x: f64| x * n * 7.0), ..Default::default() };
        tdt.push(tracker.observe(tdt.len() as u32 + 1, &s, &an, &sc).tdt);
    }
    assert_eq!(tdt, [0.0, 0.0, 1.0, 1.0]);
    // The 3-D heading survives a checkpoint, bit for bit.
    let mut w = Writer::default();
    tracker.encode(&mut w);
    let back = MetricsTracker::<Vec3A>::decode(&mut Reader::new(&w.0, 0)).expect("whole");
    assert_eq!(back, tracker);
}

#[test]
fn the_3d_sums_do_not_depend_on_the_thread_count() {
    // 6000 defenders (six parallel chunks) in a noisy shell, half alerted,
    // and 300 threats: the sums at 1 and 2 rayon threads are equal, f64 bits
    // included (every float sum is sequential, every count an integer).
    let mut sc = scenario("barrier");
    let q = Vec3A::new(0.5, 0.25, -1.0);
    let mut rng = Rng(7);
    let def: Vec<(u32, Vec3A, bool)> =
        (0..6000).map(|i| ((i % 3) as u32, rng.direction() * (0.8 + 0.4 * rng.next() as f32), i % 2 == 0)).collect();
    let threats: Vec<(Vec3A, Vec3A)> =
        (0..300).map(|_| (Vec3A::new(60.0, 10.0, 40.0) + rng.direction() * 8.0, rng.direction() * 12.0)).collect();
    let mut a = state(&mut sc, q, &def, &threats);
    let run = |threads: usize, a: &mut Agents<Vec3A>| {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().expect("a pool");
        pool.install(|| sums3(a, q, &sc))
    };
    let (one, two) = (run(1, &mut a), run(2, &mut a));
    assert_eq!(one, two);
    assert!(one.drur_count > 0 && one.gap_dev2.iter().all(|&d| d > 0.0), "{one:?}");
}

/// Main's (56c7fc4) metric sums of a shipped scenario's CPU state after
/// `steps` steps: the counts, then the bits of `sum_r`, `sum_r2`,
/// `gap_dev2`, and the threats' position and velocity sums (x, y).
struct Main {
    name: &'static str,
    steps: u32,
    counts: [u32; 5],
    bits: [[u64; 3]; 3],
    threat: [[u64; 2]; 2],
}

/// Printed by main's code (the sums at 56c7fc4, f64 bits).
const MAIN: [Main; 2] = [
    Main {
        name: "barrier",
        steps: 120,
        counts: [126, 126, 0, 25, 0],
        bits: [
            [0x4064dc4e30000000, 0x40945bd87a000000, 0x40a0eb20e2000000],
            [0x40a2365c93d54bf0, 0x40dfe62841e34d80, 0x40f27c3fb579a92a],
            [0x3fd6583649475322, 0x3fb04b7bff5878e1, 0x3fd6873c7b3d5911],
        ],
        threat: [[0x40d2b2d819c00000, 0x4012a55bbe000000], [0xc0a0cb69a7800000, 0x3ffe33ecac400000]],
    },
    Main {
        name: "threat_turn",
        steps: 150,
        counts: [126, 126, 0, 37, 40],
        bits: [
            [0x4064ccbdf4000000, 0x40945a1f84800000, 0x40a0f01e52000000],
            [0x40a21c6ce6da52c4, 0x40dfe0277306049f, 0x40f2874bdb6bfd6a],
            [0x3fd782262162c4bc, 0x3fabd0629e3ec978, 0x3fda26136e4f2947],
        ],
        threat: [[0x40ca40a836800000, 0x409df4a0e5a80000], [0xc09be321ed400000, 0x40884eb498000000]],
    },
];

#[test]
fn the_2d_sums_are_mains_bits_and_lift_to_the_3d_radial_sums() {
    for m in &MAIN {
        let sc = scenario(m.name);
        let mut sim: CpuSim = CpuSim::new(&sc);
        for _ in 0..m.steps {
            sim.step();
        }
        let s = sim.metric_sums()[0];
        let bits = |v: &[f64]| -> Vec<u64> { v.iter().map(|x| x.to_bits()).collect() };
        assert_eq!([s.in_band, s.in_strict, s.core, s.drur_count, s.n_barrier], m.counts, "{}", m.name);
        assert_eq!([bits(&s.sum_r), bits(&s.sum_r2), bits(&s.gap_dev2)].concat(), m.bits.concat(), "{}", m.name);
        assert_eq!([bits(&s.threat_sum_pos), bits(&s.threat_sum_vel)].concat(), {
            let [p, v] = m.threat;
            [p[0], p[1], 0, v[0], v[1], 0]
        });

        // The same state lifted to z = 0: every radial and threat sum is the
        // 2-D bits (a zero component adds an exact +0), and so is the DRUR
        // count (the cone about an in-plane axis cut by the plane is the
        // sector; the two tests agree away from the edge, as here).
        let q = sim.leaders().q_d;
        let mut a3 = Agents::<Vec3A>::filled(sim.agents.len(), sim.agents.n_defense);
        a3.pos = sim.agents.pos.iter().map(|p| p.extend(0.0).into()).collect();
        a3.vel = sim.agents.vel.iter().map(|p| p.extend(0.0).into()).collect();
        a3.class.clone_from(&sim.agents.class);
        a3.alert.clone_from(&sim.agents.alert);
        a3.barrier.clone_from(&sim.agents.barrier);
        let s3 = sums3(&mut a3, q.extend(0.0).into(), &sc);
        assert_eq!(
            (s3.in_band, s3.in_strict, s3.core, s3.n_barrier, s3.sum_r, s3.sum_r2),
            (s.in_band, s.in_strict, s.core, s.n_barrier, s.sum_r, s.sum_r2)
        );
        assert_eq!((s3.threat_sum_pos, s3.threat_sum_vel), (s.threat_sum_pos, s.threat_sum_vel));
        assert_eq!(s3.drur_count, s.drur_count, "{}", m.name);
    }
}
