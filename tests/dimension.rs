//! The dimension-free parts of the step instantiated in 3-D (`glam::Vec3A`),
//! which the runners do not build yet: the agent state and its checkpoint
//! codec, the reductions of the threat analysis, the analysis and the barrier
//! selection.
//!
//! In the plane `z = 0` the 3-D instance must give the 2-D instance's bits
//! exactly: a zero third component adds `+0` to every sum, dot product and
//! squared length, and IEEE addition of zero is exact, so nothing may differ.
//! Off the plane, hand-built configurations check the 3-D numbers themselves.

use glam::{Vec2, Vec3A};
use skinswarm::analysis::{analyse_threats, centroid, ThreatAnalysis};
use skinswarm::codec::{Reader, Writer};
use skinswarm::cpu::reduce_threats::cluster::{azimuth_clusters, cluster_sums};
use skinswarm::cpu::reduce_threats::{reduce_spread, reduce_threats};
use skinswarm::cpu::select_barrier::select_toward;
use skinswarm::params::{ResponseParams, OUTER, THREAT_CLASS};
use skinswarm::space::Vector;
use skinswarm::state::{AgentArray, Agents};

/// The plane's points as 3-D points with `z = 0`.
fn lift(v: &[Vec2]) -> Vec<Vec3A> {
    v.iter().map(|p| Vec3A::new(p.x, p.y, 0.0)).collect()
}

/// The planar part of a 3-D point, which must have `z = 0` (+0 or -0).
fn flat(p: Vec3A) -> Vec2 {
    assert_eq!(p.z, 0.0, "{p:?} left the plane");
    Vec2::new(p.x, p.y)
}

/// A defense of `n_def` agents and `n_threat` threats scattered by a fixed
/// linear congruential generator (values spread over several magnitudes),
/// every third threat sensed, every other defender alerted.
struct Setup {
    pos: Vec<Vec2>,
    class: Vec<u32>,
    alert: Vec<u32>,
    sensed: Vec<u32>,
    n_def: usize,
}

fn setup(n_def: usize, n_threat: usize) -> Setup {
    let mut x = 0x2545_f491_u64;
    let mut next = || {
        x = x.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1_442_695_040_888_963_407);
        ((x >> 40) as f32 / (1u64 << 24) as f32 - 0.5) * 400.0
    };
    let pos: Vec<Vec2> = (0..n_def + n_threat).map(|_| Vec2::new(next(), next() + 150.0)).collect();
    let class = (0..pos.len()).map(|i| if i < n_def { (i % 3) as u32 } else { THREAT_CLASS }).collect();
    let alert = (0..pos.len()).map(|i| (i < n_def && i % 2 == 0) as u32).collect();
    let sensed = (0..pos.len()).map(|i| (i >= n_def && i % 3 == 0) as u32).collect();
    Setup { pos, class, alert, sensed, n_def }
}

#[test]
fn the_state_holds_vectors_of_its_space() {
    let mut a = Agents::<Vec3A>::filled(5, 2);
    a.pos = (0..5).map(|i| Vec3A::new(i as f32, -(i as f32), 0.5 * i as f32)).collect();
    a.vel[3] = Vec3A::new(1.0, 2.0, 3.0);
    // A 3-D vector is 16 bytes (WGSL's `vec3<f32>` stride); five u32 arrays of 4.
    assert_eq!(a.bytes(AgentArray::Pos).len(), 5 * 16);
    assert_eq!(AgentArray::bytes_per_agent::<Vec3A>(), 2 * 16 + 5 * 4);
    // The checkpoint's arrays round-trip, z included.
    let mut w = Writer::default();
    a.encode_arrays(&mut w);
    let bytes = w.0;
    let back = Agents::<Vec3A>::decode_arrays(&mut Reader::new(&bytes, 0), 2).expect("a whole record");
    assert_eq!(back, a);
    // Members: concatenated and taken apart again.
    let (all, ranges) = Agents::concat(&[a.clone(), a.clone()]);
    assert_eq!(all.len(), 10);
    assert_eq!(all.member(&ranges[1]), a);
}

#[test]
fn the_planar_codec_is_unchanged() {
    // A 2-D record is a length and x, y bits per vector, as before the state
    // was generic (checkpoint format v3).
    let mut a = Agents::<Vec2>::filled(1, 1);
    a.pos[0] = Vec2::new(1.0, -2.0);
    let mut w = Writer::default();
    a.encode_arrays(&mut w);
    let bytes = w.0;
    let mut head = 1u64.to_le_bytes().to_vec();
    head.extend(1.0f32.to_le_bytes());
    head.extend((-2.0f32).to_le_bytes());
    assert_eq!(&bytes[..16], &head[..]);
}

#[test]
fn reductions_in_the_plane_are_the_planar_bits() {
    let s = setup(300, 1700);
    let pos3 = lift(&s.pos);
    let (mut sc2, mut sc3) = (Vec::new(), Vec::new());
    let sums2 = reduce_threats(&s.pos, &s.class, &s.alert, &s.sensed, s.n_def, &mut sc2);
    let sums3 = reduce_threats(&pos3, &s.class, &s.alert, &s.sensed, s.n_def, &mut sc3);
    assert_eq!(flat(sums3.sum_pos), sums2.sum_pos);
    assert_eq!(
        (sums3.n_perceived, sums3.n_alerted, sums3.n_alerted_outer),
        (sums2.n_perceived, sums2.n_alerted, sums2.n_alerted_outer)
    );
    let (p2, p3) = (centroid(&sums2).expect("threats"), centroid(&sums3).expect("threats"));
    let mut pairs = Vec::new();
    let spread2 = reduce_spread(&s.pos, &s.sensed, s.n_def, p2, &mut pairs);
    let spread3 = reduce_spread(&pos3, &s.sensed, s.n_def, p3, &mut pairs);
    assert_eq!(spread3, spread2);

    let r = ResponseParams::default();
    let q2 = Vec2::new(3.0, -7.0);
    let q3 = Vec3A::new(3.0, -7.0, 0.0);
    let an2 = analyse_threats(&sums2, &spread2, s.n_def, q2, &r);
    let an3: ThreatAnalysis<Vec3A> = analyse_threats(&sums3, &spread3, s.n_def, q3, &r);
    assert_eq!(flat(an3.d_threat), an2.d_threat);
    assert_eq!(flat(an3.p_c), an2.p_c);
    assert_eq!((an3.kappa, an3.i_threat, an3.n_barrier), (an2.kappa, an2.i_threat, an2.n_barrier));
    assert!(an2.n_barrier > 0, "the configuration deploys a barrier, so the selection below selects");

    // The barrier selection: the same units.
    let n_def = s.n_def;
    let (mut b2, mut b3) = (vec![0u32; n_def], vec![0u32; n_def]);
    let (mut k2, mut k3) = (vec![0u32; n_def], vec![0u32; n_def]);
    let class_outer: Vec<u32> = (0..s.pos.len()).map(|i| if i < n_def { OUTER as u32 } else { THREAT_CLASS }).collect();
    let candidates = (0..n_def).filter(|&i| s.alert[i] != 0).count() as u32;
    select_toward(&mut b2, &mut k2, &s.pos, &class_outer, &s.alert, q2, an2.d_threat, an2.n_barrier, candidates);
    select_toward(&mut b3, &mut k3, &pos3, &class_outer, &s.alert, q3, an3.d_threat, an3.n_barrier, candidates);
    assert_eq!(k3, k2);
    assert_eq!(b3, b2);
    assert_eq!(b2.iter().filter(|&&b| b != 0).count() as u32, an2.n_barrier.min(candidates));

    // The clusters' sums over the planar clusters.
    let mut of = Vec::new();
    let clusters = azimuth_clusters(&s.pos, &s.sensed, s.n_def, q2, (2, 4), &mut of);
    let c2 = cluster_sums(&s.pos, &of, clusters, &mut sc2, &mut pairs);
    let c3 = cluster_sums(&pos3, &of, clusters, &mut sc3, &mut pairs);
    assert!(clusters.n >= 1);
    for k in 0..clusters.n as usize {
        assert_eq!(flat(c3.sum_pos[k]), c2.sum_pos[k]);
        assert_eq!(c3.spread[k], c2.spread[k]);
    }
}

#[test]
fn reductions_off_the_plane() {
    // Two defenders at the origin; four threats on a unit circle in the plane
    // z = 5 about (0, 0, 5): their centre is (0, 0, 5) exactly (the sum is
    // (0, 0, 20)), every distance to it is 1 (mu_d = 1, sigma_d = 0), and the
    // threat direction from q_d = 0 is +z.
    let n_def = 2;
    let mut pos = vec![Vec3A::ZERO; n_def];
    pos.extend([
        Vec3A::new(1.0, 0.0, 5.0),
        Vec3A::new(-1.0, 0.0, 5.0),
        Vec3A::new(0.0, 1.0, 5.0),
        Vec3A::new(0.0, -1.0, 5.0),
    ]);
    let class: Vec<u32> = (0..pos.len()).map(|i| if i < n_def { OUTER as u32 } else { THREAT_CLASS }).collect();
    let alert: Vec<u32> = (0..pos.len()).map(|i| (i < n_def) as u32).collect();
    let sensed: Vec<u32> = (0..pos.len()).map(|i| (i >= n_def) as u32).collect();
    let mut scratch = Vec::new();
    let sums = reduce_threats(&pos, &class, &alert, &sensed, n_def, &mut scratch);
    assert_eq!(sums.sum_pos, Vec3A::new(0.0, 0.0, 20.0));
    let p_c = centroid(&sums).expect("four threats");
    assert_eq!(p_c, Vec3A::new(0.0, 0.0, 5.0));
    let spread = reduce_spread(&pos, &sensed, n_def, p_c, &mut Vec::new());
    assert_eq!((spread.sum_dist, spread.sum_dist2), (4.0, 4.0));
    let an = analyse_threats(&sums, &spread, n_def, Vec3A::ZERO, &ResponseParams::default());
    assert_eq!((an.mu_d, an.sigma_d), (1.0, 0.0));
    assert_eq!(an.d_threat, Vec3A::Z);

    // The selection picks the defender best aligned with +z: of units at
    // +x, -z, (0, 0.6, 0.8) and +z (all alerted, outer), the one at +z, then
    // the one at 36.87 degrees from it.
    let mut pos = vec![Vec3A::X * 10.0, -Vec3A::Z * 10.0, Vec3A::new(0.0, 6.0, 8.0), Vec3A::Z * 10.0];
    pos.push(Vec3A::new(0.0, 0.0, 50.0));
    let class = vec![OUTER as u32, OUTER as u32, OUTER as u32, OUTER as u32, THREAT_CLASS];
    let alert = vec![1, 1, 1, 1, 0];
    let (mut barrier, mut keys) = (vec![0u32; 4], vec![0u32; 4]);
    select_toward(&mut barrier, &mut keys, &pos, &class, &alert, Vec3A::ZERO, Vec3A::Z, 2, 4);
    assert_eq!(barrier, [0, 0, 1, 1]);
    assert_eq!(<Vec3A as Vector>::DIM, 3);
}

#[test]
fn two_fronts_at_different_elevations_are_two_clusters_on_the_sphere() {
    use skinswarm::cpu::dimension::Model;
    // Defense at the origin; 30 threats 200 away at elevation +40 degrees,
    // azimuth 0 (spread over a few degrees), and 20 at elevation -20 degrees,
    // azimuth 120: two directions 87 degrees apart, each front a few bins wide.
    let at = |elev: f32, azim: f32, d: f32| {
        let (e, a) = (elev.to_radians(), azim.to_radians());
        Vec3A::new(e.cos() * a.cos(), e.cos() * a.sin(), e.sin()) * d
    };
    let n_def = 3;
    let mut pos = vec![Vec3A::ZERO; n_def];
    pos.extend((0..30).map(|k| at(40.0 + (k % 5) as f32, (k / 5) as f32, 200.0)));
    pos.extend((0..20).map(|k| at(-20.0 - (k % 4) as f32, 120.0 + (k / 4) as f32, 200.0)));
    let sensed: Vec<u32> = (0..pos.len()).map(|i| (i >= n_def) as u32).collect();
    let mut of = Vec::new();
    let clusters = <Vec3A as Model>::front_clusters(&pos, &sensed, n_def, Vec3A::ZERO, (2, 4), &mut of);
    assert_eq!(clusters.n, 2);
    assert_eq!(&clusters.count[..2], &[30, 20], "the larger front is cluster 0");
    assert!(of[n_def..n_def + 30].iter().all(|&c| c == 0));
    assert!(of[n_def + 30..].iter().all(|&c| c == 1));
    // Their centres (the mean of each front's positions) point at the fronts:
    // within the fronts' own spread of 5 degrees.
    let s = cluster_sums(&pos, &of, clusters, &mut Vec::new(), &mut Vec::new());
    let c0 = s.sum_pos[0] / 30.0;
    let c1 = s.sum_pos[1] / 20.0;
    assert!(c0.normalize().dot(at(42.0, 2.5, 1.0)) > 5f32.to_radians().cos());
    assert!(c1.normalize().dot(at(-21.5, 122.0, 1.0)) > 5f32.to_radians().cos());
}
