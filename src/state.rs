//! Agent state as structure-of-arrays, sized once per run, and the two
//! virtual leaders. In one simulation, defense agents occupy ids
//! `0..n_defense`, ordered by class (inner, middle, outer); threat agents
//! follow. An ensemble keeps its members back to back in one set of arrays,
//! each member laid out as if alone ([`MemberRange`]).

use glam::{Vec2, Vec3A};

pub use crate::buffers::AgentArray;
use crate::buffers::{has_flag, step_buffers, Element};
use crate::codec::{Reader, Truncated, Writer};
use crate::params::{ThreatParams, MAX_THREAT_GROUPS, NUM_CLASSES, THREAT_CLASS};
use crate::rng::{uniform01, Purpose};
use crate::scenario::Scenario;
use crate::space::Vector;

/// Minimum agents per rayon task in the per-agent passes (and the metric sums).
pub const PAR_CHUNK: usize = 1024;

/// The agent state from the `state` rows of the buffer table
/// ([`crate::buffers::step_buffers!`]): [`Agents`] and [`AgentSlices`] get a
/// field per array; the byte views by [`AgentArray`] (the GPU backend's upload,
/// readback and renumbering loop over [`AGENT_ARRAYS`]), concatenation, member
/// copies, slicing and the checkpoint's arrays are written over the rows.
macro_rules! agent_arrays {
    (
        state { $( $(#[$doc:meta])* $var:ident $name:ident $([$($alias:literal),+])? : $t:ty = $init:expr $(, $flag:ident)* ; )* }
        $($rest:tt)*
    ) => {
        /// Agent state (structure of arrays), in the space of vector `V` (2-D:
        /// `Vec2`, the only instance the runners build so far).
        #[derive(Clone, Debug, PartialEq)]
        pub struct Agents<V: Vector + Element = Vec2> {
            /// Number of defense agents (ids `0..n_defense` in one simulation; in an
            /// ensemble, the total of the members, each member's own first).
            pub n_defense: usize,
            $($(#[$doc])* pub $name: Vec<$t>,)*
        }

        /// One member's agents as mutable slices of the shared arrays, indexed by the
        /// member's own ids (`0..len`, defense first).
        pub struct AgentSlices<'a, V: Vector + Element = Vec2> {
            /// Defense agents (ids `0..n_defense`).
            pub n_defense: usize,
            $($(#[$doc])* pub $name: &'a mut [$t],)*
        }

        impl<V: Vector + Element> Agents<V> {
            /// `n` agents, the first `n_defense` of them defense, every array at
            /// the table's initial value (at rest, no alerts, class 0, each its
            /// own id); a test sets what it needs with `Agents { pos, ..filled }`.
            pub fn filled(n: usize, n_defense: usize) -> Self {
                Agents { n_defense, $($name: (0..n).map($init).collect(),)* }
            }

            /// The array `a` as bytes.
            pub fn bytes(&self, a: AgentArray) -> &[u8] {
                match a {
                    $(AgentArray::$var => bytemuck::cast_slice(&self.$name),)*
                }
            }

            /// The array `a` as mutable bytes.
            pub fn bytes_mut(&mut self, a: AgentArray) -> &mut [u8] {
                match a {
                    $(AgentArray::$var => bytemuck::cast_slice_mut(&mut self.$name),)*
                }
            }

            /// Writes the checkpointed arrays, in the table's order (each as its
            /// length, then its values' bits).
            pub fn encode_arrays(&self, w: &mut Writer) {
                $(if has_flag!(checkpoint [$($flag)*]) {
                    <$t as Element>::put(w, &self.$name);
                })*
            }

            /// Reads what [`Agents::encode_arrays`] wrote: the arrays must have
            /// one length, at least `n_defense`; those not checkpointed start at
            /// their initial value.
            pub fn decode_arrays(r: &mut Reader<'_>, n_defense: usize) -> Result<Self, Truncated> {
                let mut n: Option<usize> = None;
                $(let $name: Vec<$t> = if has_flag!(checkpoint [$($flag)*]) {
                    let v = <$t as Element>::get(r)?;
                    if *n.get_or_insert(v.len()) != v.len() {
                        return Err(Truncated);
                    }
                    v
                } else {
                    Vec::new()
                };)*
                let n = n.ok_or(Truncated)?;
                if n_defense > n {
                    return Err(Truncated);
                }
                Ok(Agents {
                    n_defense,
                    $($name: if has_flag!(checkpoint [$($flag)*]) { $name } else { (0..n).map($init).collect() },)*
                })
            }

            /// The members' agents back to back in one set of arrays, and where each
            /// member lies. Ids (`orig_id`) stay each member's own.
            pub fn concat(parts: &[Self]) -> (Self, Vec<MemberRange>) {
                let n: usize = parts.iter().map(Agents::len).sum();
                let mut all = Agents {
                    n_defense: parts.iter().map(|p| p.n_defense).sum(),
                    $($name: Vec::with_capacity(n),)*
                };
                let mut ranges = Vec::with_capacity(parts.len());
                for p in parts {
                    ranges.push(MemberRange { start: all.len(), n_defense: p.n_defense, len: p.len() });
                    $(all.$name.extend_from_slice(&p.$name);)*
                }
                (all, ranges)
            }

            /// A copy of one member's agents (as if it ran alone).
            pub fn member(&self, r: &MemberRange) -> Self {
                let s = r.start..r.start + r.len;
                Agents { n_defense: r.n_defense, $($name: self.$name[s.clone()].to_vec(),)* }
            }

            /// All agents as one member's mutable slices (a single simulation).
            pub fn as_slices(&mut self) -> AgentSlices<'_, V> {
                AgentSlices { n_defense: self.n_defense, $($name: &mut self.$name,)* }
            }

            /// Mutable views of the members' agents (`ranges` back to back from 0, as
            /// made by [`Agents::concat`]).
            pub fn split_members(&mut self, ranges: &[MemberRange]) -> Vec<AgentSlices<'_, V>> {
                fn take<'a, T>(v: &mut &'a mut [T], n: usize) -> &'a mut [T] {
                    let (head, tail) = std::mem::take(v).split_at_mut(n);
                    *v = tail;
                    head
                }
                let mut out = Vec::with_capacity(ranges.len());
                $(let mut $name = &mut self.$name[..];)*
                for r in ranges {
                    out.push(AgentSlices { n_defense: r.n_defense, $($name: take(&mut $name, r.len),)* });
                }
                out
            }
        }

        impl<V: Vector + Element> AgentSlices<'_, V> {
            /// Hands every array of the member to `visitor`, in the table's
            /// order (the renumbering permutes them all alike).
            pub fn visit_arrays<A: ArrayVisitor>(&mut self, visitor: &mut A) {
                $(visitor.visit(&mut *self.$name);)*
            }

            /// The member's array `a` as bytes.
            pub fn bytes(&self, a: AgentArray) -> &[u8] {
                match a {
                    $(AgentArray::$var => bytemuck::cast_slice(&*self.$name),)*
                }
            }
        }
    };
}

step_buffers!(agent_arrays);

/// What is done to each agent array alike ([`AgentSlices::visit_arrays`]).
pub trait ArrayVisitor {
    /// Visits one array.
    fn visit<T: bytemuck::Pod>(&mut self, v: &mut [T]);
}

/// The per-agent arrays of [`Agents`], in the table's order.
pub const AGENT_ARRAYS: &[AgentArray] = AgentArray::ALL;

impl<V: Vector + Element> Agents<V> {
    /// Total number of agents.
    pub fn len(&self) -> usize {
        self.pos.len()
    }
    /// Whether there are no agents.
    pub fn is_empty(&self) -> bool {
        self.pos.is_empty()
    }
    /// Number of threat agents.
    pub fn n_threat(&self) -> usize {
        self.len() - self.n_defense
    }
}

/// Where one member of an ensemble lies in the shared agent arrays: agents
/// `start..start + len`, its defense first (`n_defense` of them), then its threats.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct MemberRange {
    /// First agent.
    pub start: usize,
    /// Defense agents of the member.
    pub n_defense: usize,
    /// Agents of the member.
    pub len: usize,
}

impl MemberRange {
    /// Threat agents of the member.
    pub fn n_threat(&self) -> usize {
        self.len - self.n_defense
    }
}

impl<V: Vector + Element> AgentSlices<'_, V> {
    /// Agents of the member.
    pub fn len(&self) -> usize {
        self.pos.len()
    }
    /// Whether the member has no agents.
    pub fn is_empty(&self) -> bool {
        self.pos.is_empty()
    }
    /// Threat agents of the member.
    pub fn n_threat(&self) -> usize {
        self.len() - self.n_defense
    }
}

/// One threat group's virtual leader.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ThreatLeader<V: Vector = Vec2> {
    /// Position `q_r`.
    pub q: V,
    /// Velocity `p_r`.
    pub p: V,
    /// Index of the waypoint the leader is heading for.
    pub next_waypoint: usize,
    /// Steps the leader still holds at its first waypoint before it starts
    /// moving (`start_step` at the start of a run).
    pub wait: u32,
}

/// The virtual leaders: the defense's and one per threat group.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Leaders<V: Vector = Vec2> {
    /// Defense leader position `q_d`.
    pub q_d: V,
    /// Defense leader velocity `p_d`.
    pub p_d: V,
    /// The threat groups' leaders (the first `n_groups` are used).
    pub threat: [ThreatLeader<V>; MAX_THREAT_GROUPS],
    /// Number of threat groups.
    pub n_groups: usize,
}

impl<V: Vector> Leaders<V> {
    /// The used threat leaders.
    pub fn threats(&self) -> &[ThreatLeader<V>] {
        &self.threat[..self.n_groups]
    }
}

/// The leaders' paths are the scenario's points (waypoints, the defense
/// leader's position and velocity) in the space of `V` (their first `V::DIM`
/// components: the loader has checked that a scenario's points have `dim`).
impl Leaders {
    /// Leaders of a planar run at its start ([`Leaders::initial_in`] in the plane).
    pub fn initial(sc: &Scenario) -> Self {
        Self::initial_in(sc)
    }
}

impl<V: Vector> Leaders<V> {
    /// Leaders at the start of a run, in the space of `V`.
    pub fn initial_in(sc: &Scenario) -> Self {
        let groups = sc.threat_groups();
        let mut threat = [ThreatLeader::default(); MAX_THREAT_GROUPS];
        for (l, g) in threat.iter_mut().zip(groups) {
            *l = ThreatLeader { q: g.waypoints[0].to(), p: V::ZERO, next_waypoint: 1, wait: g.start_step };
            if l.wait == 0 {
                l.p = l.velocity(g);
            }
        }
        Leaders {
            q_d: sc.defense.leader_position.to(),
            p_d: sc.defense.leader_velocity.to(),
            threat,
            n_groups: groups.len(),
        }
    }

    /// Advances the leaders by one step `dt`: the defense leader moves at
    /// `p_d`; each threat leader holds until its start step, then moves along
    /// its waypoints at its speed and stops at the last.
    pub fn advance(&mut self, sc: &Scenario) {
        self.q_d += self.p_d * sc.dt;
        for (l, g) in self.threat.iter_mut().zip(sc.threat_groups()) {
            l.advance(g, sc.dt);
        }
    }
}

impl<V: Vector> ThreatLeader<V> {
    /// Velocity toward the next waypoint (zero once arrived).
    fn velocity(&self, g: &ThreatParams) -> V {
        match g.waypoints.get(self.next_waypoint) {
            Some(w) => crate::model::radial_unit(w.to::<V>(), self.q) * g.leader_speed,
            None => V::ZERO,
        }
    }

    /// One step `dt` of group `g`'s leader.
    fn advance(&mut self, g: &ThreatParams, dt: f32) {
        if self.wait > 0 {
            self.wait -= 1;
            if self.wait == 0 {
                self.p = self.velocity(g);
            }
            return;
        }
        let mut travel = g.leader_speed * dt;
        while travel > 0.0 {
            let Some(w) = g.waypoints.get(self.next_waypoint) else {
                break;
            };
            let w: V = w.to();
            let gap = (w - self.q).length();
            if gap <= travel {
                self.q = w;
                travel -= gap;
                self.next_waypoint += 1;
            } else {
                self.q += (w - self.q) / gap * travel;
                travel = 0.0;
            }
        }
        self.p = self.velocity(g);
    }
}

/// A point uniform in the disk of radius `radius` about `centre`, from the
/// counter-based streams of agent `id`.
pub fn place_in_disk(seed: u64, id: u32, centre: Vec2, radius: f32) -> Vec2 {
    let u = uniform01(seed, id, Purpose::PlaceRadius);
    let a = uniform01(seed, id, Purpose::PlaceAngle) * std::f32::consts::TAU;
    centre + radius * u.sqrt() * Vec2::new(a.cos(), a.sin())
}

/// A point uniform in the ball of radius `radius` about `centre` (3-D), from
/// the counter-based streams of agent `id`: the distance `radius u^(1/3)`, the
/// direction uniform on the sphere (`z = 1 - 2 v` uniform in [-1, 1], the
/// azimuth the disk's angle stream). Its projection is not the disk's point:
/// the streams are shared, the distributions are each dimension's own.
pub fn place_in_ball(seed: u64, id: u32, centre: Vec3A, radius: f32) -> Vec3A {
    let u = uniform01(seed, id, Purpose::PlaceRadius);
    let a = uniform01(seed, id, Purpose::PlaceAngle) * std::f32::consts::TAU;
    let z = 1.0 - 2.0 * uniform01(seed, id, Purpose::PlaceElevation);
    let s = (1.0 - z * z).max(0.0).sqrt();
    centre + radius * u.cbrt() * Vec3A::new(s * a.cos(), s * a.sin(), z)
}

/// A point uniform in the disk (2-D) or the ball (3-D) of radius `radius`
/// about `centre`: [`place_in_disk`] or [`place_in_ball`].
pub fn place_uniform<V: Vector>(seed: u64, id: u32, centre: V, radius: f32) -> V {
    let c = crate::params::Point::of(centre).xyz_array();
    let p = match V::DIM {
        2 => place_in_disk(seed, id, Vec2::new(c[0], c[1]), radius).extend(0.0).to_array(),
        _ => place_in_ball(seed, id, Vec3A::from_array(c), radius).to_array(),
    };
    V::from_slice(&p)
}

/// The centre of a threat group's placement disk (ball): its first waypoint,
/// moved `swarm_behind` against the first leg of its path (toward `q_d` for a
/// path of one waypoint; not moved when that direction is undefined).
pub fn swarm_centre<V: Vector>(t: &crate::params::ThreatParams, q_d: V) -> V {
    let w0: V = t.waypoints[0].to();
    if t.swarm_behind == 0.0 {
        return w0;
    }
    let ahead = t.waypoints.get(1).map_or(q_d, |w| w.to()) - w0;
    // glam's `normalize_or_zero`, written over `Vector`: `ahead * (1 / |ahead|)`,
    // zero where that reciprocal is not finite and positive.
    let rcp = 1.0 / ahead.length();
    let unit = if rcp.is_finite() && rcp > 0.0 { ahead * rcp } else { V::ZERO };
    w0 - unit * t.swarm_behind
}

/// Initial agents of a scenario: defense uniform in a disk about `q_d`, each
/// threat group's agents (after the previous groups', class
/// `THREAT_CLASS + group`) uniform in a disk about its first waypoint (or
/// `swarm_behind` behind it, [`swarm_centre`]), all at rest.
pub fn initial_agents(sc: &Scenario) -> Agents {
    initial_agents_in(sc)
}

/// [`initial_agents`] in the space of `V`: the disks are balls in 3-D ([`place_uniform`]).
pub fn initial_agents_in<V: Vector + Element>(sc: &Scenario) -> Agents<V> {
    let n_def = sc.n_defense();
    let n = n_def + sc.n_threat();
    let mut class = Vec::with_capacity(n);
    for k in 0..NUM_CLASSES {
        class.extend(std::iter::repeat_n(k as u32, sc.defense.counts[k] as usize));
    }
    for (g, t) in sc.threat_groups().iter().enumerate() {
        class.extend(std::iter::repeat_n(THREAT_CLASS + g as u32, t.count as usize));
    }
    let q_d: V = sc.defense.leader_position.to();
    let centres: Vec<V> = sc.threat_groups().iter().map(|t| swarm_centre(t, q_d)).collect();
    let mut pos: Vec<V> = (0..n)
        .map(|i| {
            if i < n_def {
                place_uniform(sc.seed, i as u32, q_d, sc.placement.defense_radius)
            } else {
                let g = (class[i] - THREAT_CLASS) as usize;
                place_uniform(sc.seed, i as u32, centres[g], sc.placement.threat_radius)
            }
        })
        .collect();
    // An agent placed inside an obstacle (issue 22) starts just outside it, as
    // the clamp of every step would put it (crate::obstacle::beta::clamp_agent).
    if !sc.obstacles.is_empty() {
        let set = crate::obstacle::ObstacleSet::new(&sc.obstacles, V::DIM);
        for p in &mut pos {
            *p = crate::obstacle::beta::clamp_agent(&set, *p, V::ZERO, 0.0).0;
        }
    }
    // The rest at the table's initial values (at rest, no alerts, each its own id).
    Agents { pos, class, ..Agents::filled(n, n_def) }
}
